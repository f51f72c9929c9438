"""The package gives what the CLI gives, bit for bit, on the paper systems: the JSON (timings aside) and the
arrays the CLI writes (NPY, PNG)."""

import numpy as np
import pytest
from PIL import Image

import metaii
from conftest import REPO, read_png, untimed


def test_system_report_equals_the_cli_json(cli):
    for name in ("paper-real", "paper-ar"):
        assert metaii.System.load(name).to_dict() == cli("system", "--system", name, "--json")


def test_fig2_json_and_npy_equal_the_cli(cli, tmp_path):
    out = tmp_path / "fig2"
    want = cli("fig2", "--z-samples", "61", "--wavelengths", "547nm", "--out", out, "--json")
    got = metaii.fig2("paper-real", z_samples=61, wavelengths=["547nm"])
    assert untimed(got.to_dict()) == untimed(want)
    yz = np.load(out / "fig2_yz_maps.npy")
    assert yz.dtype == got.yz_maps.dtype and np.array_equal(yz, got.yz_maps)
    assert np.array_equal(np.load(out / "fig2_focal_plane.npy"), got.focal_plane)
    # The CSV columns are the arrays too, printed to 10 significant digits.
    mtf = np.loadtxt(out / "fig2_mtf.csv", delimiter=",", skiprows=1)
    assert np.allclose(mtf[:, 0], got.mtf_freq_per_m, rtol=1e-9, atol=0) and np.allclose(mtf[:, 1], got.mtf_x, rtol=1e-9, atol=1e-12)
    on_axis = np.loadtxt(out / "fig2_on_axis.csv", delimiter=",", skiprows=1)
    assert np.allclose(on_axis[:, 0], got.z_m, rtol=1e-9, atol=0) and np.allclose(on_axis[:, 1], got.on_axis, rtol=1e-9, atol=1e-12)


def test_fig2_off_axis_equals_the_cli(cli, tmp_path):
    want = cli("fig2", "--z-samples", "41", "--wavelengths", "547nm", "--field-angle", "5deg", "--field-azimuth", "30deg", "--out", tmp_path / "f", "--json")
    got = metaii.fig2("paper-real", z_samples=41, wavelengths=["547nm"], field_angle="5deg", field_azimuth=np.radians(30))
    assert untimed(got.to_dict()) == untimed(want)
    x, y = got.chief_ray_point_m
    assert x > 0 and y > 0 and abs(y / x - np.tan(np.radians(30))) < 1e-12


def test_render_json_and_png_equal_the_cli(cli, tmp_path):
    for system in ("paper-real", "paper-ar"):
        png = tmp_path / f"{system}.png"
        want = cli("render", "--system", system, "--scene", system, "--out", png, "--json")
        got = metaii.render(system, scene=system)
        assert untimed(got.to_dict()) == untimed(want)
        assert got.eia.dtype == np.uint8
        assert np.array_equal(np.asarray(Image.open(png).convert("RGB")), got.eia)


def test_render_of_layer_arrays_equals_the_scene_file():
    """The paper scene's layers handed over as arrays (with the file's z and auto pitch) render its EIA."""
    tomllib = pytest.importorskip("tomllib")  # Python 3.11+

    scene = REPO / "data" / "scenes" / "paper-real.toml"
    layers = [
        (np.asarray(Image.open(scene.parent / layer["image"]).convert("RGB")), layer["z"], layer["pitch"])
        for layer in tomllib.loads(scene.read_text())["layer"]
    ]
    assert layers[0][2] == "auto"
    from_arrays = metaii.render("paper-real", layers)
    assert np.array_equal(from_arrays.eia, metaii.render("paper-real", scene=scene).eia)
    assert from_arrays.layers == 2


def test_view_json_and_png_equal_the_cli(cli, tmp_path):
    png = tmp_path / "retina.png"
    want = cli("view", "--scene", "paper-real", "--focus", "-36.25mm", "--retina", "96", "--out", png, "--json")
    got = metaii.view("paper-real", "paper-real", focus="-36.25mm", retina=96)
    assert untimed(got.to_dict()) == untimed(want)
    code = np.floor(np.clip(got.image, 0.0, 1.0) * 65535.0 + 0.5).astype(np.uint16)  # Rust's round(): half away from 0
    assert np.array_equal(read_png(png), np.transpose(code, (1, 2, 0)))


def test_rcwa_cell_equals_the_cli(cli):
    want = cli("rcwa", "--width", "200nm", "--wavelength", "630nm", "--harmonics", "25", "--json")
    got = metaii.rcwa.solve("200nm", 630e-9, harmonics=25)
    assert untimed(got.to_dict()) == untimed(want)
    assert got.t00 == complex(want["t00_re"], want["t00_im"])


def test_rcwa_with_materials_equals_the_cli(cli, tmp_path):
    """Materials by name and by YAML file (as str or Path) give the CLI's numbers; a flat material file is the
    constant index bit for bit."""
    want = cli("rcwa", "--width", "200nm", "--wavelength", "460nm", "--harmonics", "25", "--n-pillar", "imprint-resin", "--n-substrate", "fused-silica", "--json")
    got = metaii.rcwa.solve("200nm", 460e-9, harmonics=25, n_pillar="imprint-resin", n_substrate="fused-silica")
    assert untimed(got.to_dict()) == untimed(want)
    flat = tmp_path / "flat.yml"
    flat.write_text("DATA:\n  - type: tabulated n\n    data: |\n        0.3 1.9\n        1.0 1.9\n")
    a = metaii.rcwa.solve("200nm", 460e-9, harmonics=25, n_pillar=flat)
    b = metaii.rcwa.solve("200nm", 460e-9, harmonics=25, n_pillar=1.9)
    assert a.t00 == b.t00 and a.pillar_nk == [1.9, 0.0]
    with pytest.raises(ValueError, match="^--n-pillar: imprint-resin: expected a wavelength within its data, 0.38 to 1 um, got 300.0 nm$"):
        metaii.rcwa.solve("200nm", 300e-9, n_pillar="imprint-resin")
    with pytest.raises(ValueError, match="^n_pillar: expected a number, a material name or a .yml file"):
        metaii.rcwa.solve("200nm", 547e-9, n_pillar=" ")


def test_library_equals_the_cli(cli, tmp_path):
    want = cli("library", "--widths", "9", "--harmonics", "9", "--wavelengths", "547nm", "--out", tmp_path, "--json")
    got = metaii.library(widths=9, harmonics=9, wavelengths=["547nm"])
    assert untimed(got.to_dict()) == untimed(want)
    assert got.t00.shape == (1, 9) and np.array_equal(got.width_m, np.asarray(want["curves"][0]["width_m"]))
    assert np.array_equal(got.phase_rad[0], np.asarray(want["curves"][0]["phase_rad"]))
