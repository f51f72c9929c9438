"""`metaii gds` read back by two independent readers, gdstk and KLayout's Python module (docs/fab.md)."""

import json
import os
import subprocess
from pathlib import Path

import numpy as np
import pytest

gdstk = pytest.importorskip("gdstk")
kdb = pytest.importorskip("klayout.db")

from conftest import REPO

#: A small array of the paper's kind: 4 x 4 lenses of 46 um (f = 580 um) on a 40 x 40 panel of 4.6 um pixels.
SYSTEM = (REPO / "data" / "systems" / "paper-real.toml").read_text()


def small_system(tmp: Path) -> Path:
    text = SYSTEM
    for key, value in [("resolution", "[40, 40]"), ("pitch", '"46um"'), ("focal_length", '"580um"')]:
        line = next(l for l in text.splitlines() if l.strip().startswith(key + " "))
        text = text.replace(line, f"{key} = {value}")
    p = tmp / "small.toml"
    p.write_text(text)
    return p


def gds(tmp: Path, *args):
    exe = Path(os.environ.get("METAII_BIN", REPO / "target" / "release" / "metaii"))
    p = subprocess.run([str(exe), "gds", *map(str, args), "--json"], capture_output=True, text=True, cwd=tmp)
    assert p.returncode == 0, p.stderr
    return json.loads(p.stdout)


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("gds")
    sys_file = small_system(tmp)
    (tmp / "hier").mkdir()
    (tmp / "flat").mkdir()
    hier = gds(tmp, "--system", sys_file, "--out", "hier/array.gds")
    flat = gds(tmp, "--system", sys_file, "--out", "flat/array.gds", "--flat")
    return tmp, hier, flat


def boxes(polygons, db=1e-9):
    """Each polygon as its rounded bounding box in database units, sorted."""
    out = []
    for pts in polygons:
        pts = np.asarray(pts)
        out.append(tuple(np.round(np.r_[pts.min(0), pts.max(0)] / db * 1e-6).astype(np.int64)))
    return sorted(out)


def test_gdstk_reads_the_counts_the_bounding_box_and_the_same_polygons_flat_and_hierarchical(built):
    tmp, hier, flat = built
    assert hier["pillars"] == flat["pillars"] > 10000
    libs = [gdstk.read_gds(str(tmp / d / "array.gds")) for d in ("hier", "flat")]
    for lib in libs:
        assert lib.unit == pytest.approx(1e-6) and lib.precision == pytest.approx(1e-9)
    polys = []
    for lib in libs:
        (top,) = lib.top_level()
        assert top.name == "ARRAY"
        polys.append(top.get_polygons(apply_repetitions=True, include_paths=False))
    assert len(polys[0]) == len(polys[1]) == hier["pillars"]
    assert boxes(p.points for p in polys[0]) == boxes(p.points for p in polys[1])
    # Per width: the side of each square, in nm, counted, against the report's cells per level.
    sides = np.round([np.ptp(p.points[:, 0]) * 1e3 for p in polys[1]]).astype(int)
    for w, n in zip(hier["width_m"], hier["cells_per_level"]):
        if w > 0:
            assert np.count_nonzero(sides == round(w * 1e9)) == n, w
    lo, hi = np.min([p.points.min(0) for p in polys[0]], 0), np.max([p.points.max(0) for p in polys[0]], 0)
    assert np.allclose(np.r_[lo, hi] * 1e-6, hier["bbox_m"], atol=1e-12)
    # The hierarchy uses array references and is much smaller than the flat file.
    assert any(r.repetition.size > 1 for c in libs[0].cells for r in c.references)
    assert hier["gds_bytes"] * 5 < flat["gds_bytes"]


def test_klayout_reads_the_same_counts_and_bounding_box(built):
    tmp, hier, flat = built
    for d, report in (("hier", hier), ("flat", flat)):
        layout = kdb.Layout()
        layout.read(str(tmp / d / "array.gds"))
        assert layout.dbu == pytest.approx(1e-3)
        top = layout.top_cell()
        layer = layout.layer(1, 0)
        it = top.begin_shapes_rec(layer)
        count, sides = 0, {}
        while not it.at_end():
            box = it.shape().bbox().transformed(it.trans())
            count += 1
            sides[box.width()] = sides.get(box.width(), 0) + 1
            it.next()
        assert count == report["pillars"]
        for w, n in zip(report["width_m"], report["cells_per_level"]):
            if w > 0:
                assert sides.get(round(w * 1e9), 0) == n
        b = top.dbbox()
        assert np.allclose(np.array([b.left, b.bottom, b.right, b.top]) * 1e-6, report["bbox_m"], atol=1e-12)


def test_a_seeded_sample_of_cells_matches_the_pillar_map_and_the_design(built):
    tmp, hier, _ = built
    level = np.load(tmp / "flat" / "pillar_map.npy")
    my, mx, n, _ = level.shape
    assert (mx, my) == (4, 4) and level.dtype == np.uint8
    lib = gdstk.read_gds(str(tmp / "flat" / "array.gds"))
    (top,) = lib.top_level()
    # Each square by its lower-left corner in nm: a width of w nm spans -floor(w/2) to +ceil(w/2) (docs/fab.md).
    by_corner = {}
    for p in top.get_polygons():
        corner = tuple(np.round(p.points.min(0) * 1e3).astype(np.int64))
        by_corner[corner] = np.ptp(p.points[:, 0]) * 1e3
    a_nm, pitch_nm, i0 = 416, 46000, -n // 2
    rng = np.random.default_rng(20261217)
    inside = np.argwhere(level != 255)
    checked = 0
    for b, a, r, c in inside[rng.choice(len(inside), 1000, replace=False)]:
        k = level[b, a, r, c]
        centre = ((a + 0.5 - mx / 2) * pitch_nm + (i0 + c + 0.5) * a_nm, (b + 0.5 - my / 2) * pitch_nm + (i0 + r + 0.5) * a_nm)
        width = round(hier["width_m"][k] * 1e9)
        got = by_corner.get(tuple(np.round(np.array(centre) - width // 2).astype(np.int64)))
        if width == 0:
            assert got is None, (b, a, r, c)
        else:
            assert got is not None and abs(got - width) < 1e-6, (b, a, r, c, got, width)
            checked += 1
    assert checked > 500


def test_preview_and_checks_are_written(built):
    tmp, hier, _ = built
    assert (tmp / "hier" / "preview.png").stat().st_size > 10000
    c = hier["checks"]
    assert c["gap_limit_m"] == pytest.approx(30e-9) and c["min_gap_inside_m"] >= 30e-9
    assert c["feature_limit_m"] == pytest.approx(50e-9)
