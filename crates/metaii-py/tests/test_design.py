"""`metaii.design_field` gives what `metaii design field` gives (timings aside), and its phase maps are the NPY
files the CLI writes."""

import numpy as np
import pytest

import metaii
from conftest import REPO, untimed


def small_system(tmp):
    """4 x 4 lenses of 100 um, f = 1.2 mm, seen from 1 mm through a 0.5 mm pupil (the corner at 12 deg)."""
    text = (REPO / "data" / "systems" / "paper-real.toml").read_text()
    for key, value in [("pitch", '"100um"'), ("focal_length", '"1.2mm"'), ("relief", '"1mm"'), ("pupil_diameter", '"0.5mm"')]:
        line = next(l for l in text.splitlines() if l.strip().startswith(key + " "))
        text = text.replace(line, f"{key} = {value}")
    p = tmp / "small.toml"
    p.write_text(text)
    return p


def test_design_field_equals_the_cli(cli, tmp_path):
    system = small_system(tmp_path)
    out = tmp_path / "design"
    want = cli("design", "field", "--system", system, "--iterations", "4", "--sweep", "3", "--out", out, "--json")
    got = metaii.design_field(str(system), iterations=4, sweep=3)
    assert untimed(got.to_dict()) == untimed(want)
    assert np.array_equal(np.load(out / "phase.npy"), got.phase)
    assert np.array_equal(np.load(out / "phase_before.npy"), got.phase_before)
    assert got.objective_after > got.objective_before and got.chief_strehl[1] > got.chief_strehl[0]
    assert got.phase.shape == (240, 240)
    # The corrected lens's layout read back by gdstk: one square pillar per drawn cell, of the set's widths.
    gdstk = pytest.importorskip("gdstk")
    lib = gdstk.read_gds(str(out / "design.gds"))
    polys = [p for cell in lib.top_level() for p in cell.get_polygons()]
    levels = np.load(out / "pillar_levels.npy")
    assert np.array_equal(levels, got.pillar_levels) and got.pillar_levels.dtype == np.uint8
    assert np.array_equal(np.load(out / "pillar_levels_before.npy"), got.pillar_levels_before)
    widths = np.array(got.width_m)
    drawn = int(np.count_nonzero((levels != 255) & (widths[np.minimum(levels, len(widths) - 1)] > 0)))
    assert len(polys) == got.gds["pillars"] and 0.9 * drawn <= len(polys) <= drawn
    sides = {round((x1 - x0) * lib.unit * 1e9) for (x0, _), (x1, _) in (p.bounding_box() for p in polys)}
    assert sides <= {round(w * 1e9) for w in got.width_m}


def toy_library(tmp):
    """33 widths to 400 nm whose delay grows to 2.2 pi at 547 nm, scaling as 1 / lambda (as the Rust test's)."""
    rows = ["width_nm,wavelength_nm,amplitude,phase_rad"]
    for lam in (460.0, 547.0, 630.0):
        for k in range(33):
            w = 400.0 * k / 32
            rows.append(f"{w},{lam},{1.0 - 0.2 * w / 400.0},{2.2 * np.pi * (w / 400.0) ** 1.5 * 547.0 / lam}")
    p = tmp / "toy.csv"
    p.write_text("\n".join(rows) + "\n")
    return p


def test_design_pillars_equals_the_cli(cli, tmp_path):
    system, library = small_system(tmp_path), toy_library(tmp_path)
    out = tmp_path / "pillars"
    want = cli("design", "pillars", "--system", system, "--library", library, "--iterations", "3", "--out", out, "--json")
    got = metaii.design_pillars(str(system), library=str(library), iterations=3)
    assert untimed(got.to_dict()) == untimed(want)
    assert np.array_equal(np.load(out / "pillar_levels.npy"), got.pillar_levels) and got.pillar_levels.dtype == np.uint8
    assert got.mean_after > got.mean_before and got.cells_changed > 0


def test_design_bifocal_equals_the_cli(cli, tmp_path):
    out = tmp_path / "bifocal"
    args = ["--focal-lengths", "5.6mm,6.1mm", "--scan", "6,12,18,24,30", "--retina", "64", "--widths", "3"]
    want = cli("design", "bifocal", *args, "--out", out, "--json")
    got = metaii.design_bifocal(focal_lengths=("5.6mm", "6.1mm"), scan=[6, 12, 18, 24, 30], retina=64, widths=3)
    assert untimed(got.to_dict()) == untimed(want)
    assert np.array_equal(np.load(out / "pillar_wx.npy"), got.pillar_wx, equal_nan=True)
    assert got.bifocal["focal_length_x_m"] == 5.6e-3 and got.search["stopped"] == "the requested pair (no search)"
    with pytest.raises(ValueError, match="focal_lengths: expected two lengths"):
        metaii.design_bifocal(focal_lengths=("5.6mm",))
    # The layout read back by gdstk: every pillar a rectangle of the library's widths, as many as reported.
    gdstk = pytest.importorskip("gdstk")
    lib = gdstk.read_gds(str(out / "design.gds"))
    (top,) = lib.top_level()
    polys = top.get_polygons()
    assert len(polys) == got.gds["pillars"] > 1000
    widths = {round(w * 1e9) for w in got.realised["widths_m"]}
    sizes = set()
    for p in polys:
        (x0, y0), (x1, y1) = p.bounding_box()
        sizes.add((round((x1 - x0) * lib.unit * 1e9), round((y1 - y0) * lib.unit * 1e9)))
    assert all(wx in widths and wy in widths for wx, wy in sizes), (sizes, widths)
    assert len(sizes) == got.gds["rectangles"]
