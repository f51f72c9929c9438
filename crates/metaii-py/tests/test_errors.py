"""Bad input raises ValueError with the CLI's one-line message; nothing crashes the interpreter."""

import numpy as np
import pytest

import metaii


def field(n=16):
    return np.ones((n, n), dtype=np.complex128)


@pytest.mark.parametrize(
    "bad, message",
    [
        (np.ones((8, 8)), "field: expected a 2-D complex128 numpy array (convert with np.asarray(x, dtype=np.complex128)), got a float64 array of shape [8, 8]"),
        (np.ones((8, 8), dtype=np.complex64), "got a complex64 array of shape [8, 8]"),
        (np.ones((2, 8, 8), dtype=np.complex128), "got a complex128 array of shape [2, 8, 8]"),
        ([[1j, 2j], [3j, 4j]], "got a list"),
    ],
)
def test_wrong_dtypes_and_shapes_are_refused_by_name(bad, message):
    with pytest.raises(ValueError, match="^field: ") as e:
        metaii.propagate(bad, 1e-6, 500e-9, 1e-4)
    assert message in str(e.value)


def test_a_nan_sample_is_refused_with_its_position():
    f = field()
    f[2, 7] = np.nan
    with pytest.raises(ValueError, match=r"^field: expected finite complex samples, got NaN\+0i at row 2, column 7$"):
        metaii.propagate(f, 1e-6, 500e-9, 1e-4)


@pytest.mark.parametrize(
    "call, message",
    [
        (lambda: metaii.propagate(field(), "1 parsec", 500e-9, 1e-4), "^pitch: "),
        (lambda: metaii.propagate(field(), 0.0, 500e-9, 1e-4), "^field: grid pitch x: expected a finite pitch > 0, got 0$"),
        (lambda: metaii.propagate(np.zeros((0, 4), np.complex128), 1e-6, 500e-9, 1e-4), r"^field: grid size: expected at least 1 x 1 samples, got 4 x 0$"),
        (lambda: metaii.propagate(field(), 1e-6, "547nn", 1e-4), "^wavelength: "),
        (lambda: metaii.propagate(field(), 1e-6, float("nan"), 1e-4), "^wavelength: expected a finite length, got nan$"),
        (lambda: metaii.propagate(field(), 1e-6, 500e-9, -1e-3), r"^z: expected a distance > 0, got -1e-3 m$"),
        (lambda: metaii.propagate(field(), 1e-6, 500e-9, 1e-3, method="rs"), "^method: expected one of auto, asm"),
        (lambda: metaii.System.load("no-such-system"), "no-such-system"),
        (lambda: metaii.fig2(lens="perfect"), "^lens: expected one of ideal, quantized, library"),
        (lambda: metaii.fig2(z_samples=2), "z-samples"),
        (lambda: metaii.fig2(levels=2.5), "^levels: expected an integer, got 2.5$"),
        (lambda: metaii.fig2(field_angle="70deg"), "^--field-angle: expected an angle from 0 to 60 deg, got 70.0000 deg$"),
        (lambda: metaii.rcwa.solve(width="500nm"), "^--width: expected a width between 0 and the period"),
        (lambda: metaii.rcwa.sweep([200e-9, 100e-9], [547e-9]), "^widths: expected strictly increasing widths$"),
        (lambda: metaii.rcwa.sweep([], [547e-9]), "^widths/wavelengths: expected at least one of each$"),
        (lambda: metaii.render(layers=[(np.zeros((4, 4)), -0.03, "auto")]), r"^layers\[0\] image: expected an \(H, W, 3\) uint8 numpy array, got a float64 array"),
        (lambda: metaii.render(layers=[(np.zeros((4, 4, 3), np.uint8), 0.0, "auto")]), r"^layers\[0\]: "),
        (lambda: metaii.render(layers=[(np.zeros((4, 4, 3), np.uint8),)]), r"^layers\[0\]: expected an \(image, z, pitch\) tuple$"),
        (lambda: metaii.render(scene="no/such.toml"), "no/such.toml"),
        (lambda: metaii.view(eia_or_scene=np.zeros((10, 10, 3), np.uint8)), r"^eia: expected the panel's 400 x 400 x 3 array, got 10 x 10 x 3 \(300 bytes\)$"),
        # The right number of bytes in the wrong shape.
        (lambda: metaii.view(eia_or_scene=np.zeros((200, 800, 3), np.uint8)), r"^eia: expected the panel's 400 x 400 x 3 array, got 200 x 800 x 3"),
        (lambda: metaii.rcwa.solve(period=None), "^period: "),
        (lambda: metaii._native._sleep(float("nan")), "^seconds: expected a finite duration, got NaN$"),
        (lambda: metaii.view(focus="far"), "^focus: "),
        (lambda: metaii.view(psf="gaussian"), "^psf: expected `wave`, `geometric`, `quantized`"),
        (lambda: metaii.focus_cue(mode="vr"), "^mode: expected one of real, ar"),
        (lambda: metaii.library(widths=1), "^--widths/--levels: expected at least 2$"),
    ],
)
def test_bad_input_raises_value_error_with_one_line(call, message):
    with pytest.raises(ValueError, match=message) as e:
        call()
    assert "\n" not in str(e.value)


def test_a_refused_call_writes_no_file(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(ValueError):
        metaii.fig2(z_samples=1)
    with pytest.raises(ValueError):
        metaii.render(scene="no/such.toml")
    assert list(tmp_path.iterdir()) == []


def test_reports_name_a_missing_attribute():
    s = metaii.System.load()
    with pytest.raises(AttributeError, match="has no attribute 'focal_lenght_m'"):
        s.focal_lenght_m
