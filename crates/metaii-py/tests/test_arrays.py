"""numpy in and out: every memory layout accepted, results handed over without a copy, sweeps equal to loops."""

import numpy as np
import pytest

import metaii


def gaussian(n=128, dx=1e-6, w0=12e-6):
    x = (np.arange(n) - n // 2) * dx
    return np.exp(-(x[None, :] ** 2 + x[:, None] ** 2) / w0**2).astype(np.complex128)


def test_a_gaussian_beam_spreads_as_the_paraxial_formula_says():
    lam, w0, z, n, dx = 500e-9, 12e-6, 0.6e-3, 128, 1e-6
    r = metaii.propagate(gaussian(n, dx, w0), dx, lam, z)
    assert r.method == "AngularSpectrum" and r.warnings == []
    zr = np.pi * w0**2 / lam
    w = w0 * np.sqrt(1 + (z / zr) ** 2)
    x = (np.arange(n) - n // 2) * dx
    want = w0 / w * np.exp(-(x**2) / w**2)
    got = np.abs(r.field[n // 2])
    assert np.linalg.norm(got - want) / np.linalg.norm(want) < 1e-3
    assert r.plan["explanation"] and r.explanation == r.plan["explanation"]


def test_a_forced_method_outside_its_region_is_warned_about_by_its_criterion():
    f = gaussian()
    short = metaii.propagate(f, 1e-6, 500e-9, 20e-6, method="fresnel")
    assert short.method == "FresnelImpulse"
    assert any("forced where the planner chose AngularSpectrum" in w for w in short.warnings)
    assert any("below the chirp-sampling limit" in w for w in short.warnings)
    # Where both are valid (paraxial, chirp sampled), the Fresnel impulse response agrees with the angular spectrum.
    far_f = metaii.propagate(f, 1e-6, 500e-9, 1.2e-3, method="fresnel")
    far_a = metaii.propagate(f, 1e-6, 500e-9, 1.2e-3, method="asm")
    assert not any("chirp" in w for w in far_f.warnings), far_f.warnings
    assert np.linalg.norm(far_f.field - far_a.field) / np.linalg.norm(far_a.field) < 1e-2


def test_c_fortran_and_strided_fields_give_the_same_result():
    f = gaussian() * np.exp(1j * np.linspace(0, 1, 128))[None, :]
    base = metaii.propagate(f, "1um", "500nm", "0.3mm").field
    big = np.zeros((256, 256), dtype=np.complex128)
    big[::2, ::2] = f
    for variant in (np.asfortranarray(f), big[::2, ::2]):
        assert np.array_equal(metaii.propagate(variant, 1e-6, 500e-9, 0.3e-3).field, base)
    assert not big[::2, ::2].flags.c_contiguous and np.asfortranarray(f).flags.f_contiguous
    # Negative strides: a reversed view gives what a contiguous copy of the same values gives.
    flipped = f[::-1, ::-1]
    assert flipped.strides[0] < 0 and flipped.strides[1] < 0
    want = metaii.propagate(np.ascontiguousarray(flipped), 1e-6, 500e-9, 0.3e-3).field
    assert np.array_equal(metaii.propagate(flipped, 1e-6, 500e-9, 0.3e-3).field, want)


def test_render_layers_in_any_layout_give_the_same_eia():
    rng = np.random.default_rng(3)
    img = rng.integers(0, 256, size=(60, 80, 3), dtype=np.uint8)
    want = metaii.render("paper-real", [(img, "-36.25mm", "auto")]).eia
    wide = np.zeros((60, 160, 3), dtype=np.uint8)
    wide[:, ::2] = img
    for variant in (np.asfortranarray(img), wide[:, ::2]):
        assert np.array_equal(metaii.render("paper-real", [(variant, -36.25e-3, "auto")]).eia, want)


def is_handed_over(a):
    """The array does not own its memory: its base object is the Rust buffer moved into numpy (no copy)."""
    return (not a.flags.owndata) and type(a.base).__name__ == "PySliceContainer" and a.base.__class__.__module__ == "builtins"


def test_returned_arrays_are_the_rust_buffers_without_a_copy():
    r = metaii.render("paper-real")
    assert is_handed_over(r.eia) and r.eia.flags.c_contiguous and r.eia.flags.writeable
    assert r.eia is r.eia  # the same object each time, not a fresh copy per access
    f = metaii.fig2("paper-real", z_samples=21, wavelengths=["547nm"])
    for name in ("yz_maps", "focal_plane", "mtf_x", "on_axis", "z_m"):
        assert is_handed_over(getattr(f, name)), name
    p = metaii.propagate(gaussian(32), 1e-6, 500e-9, 1e-4)
    assert is_handed_over(p.field) and p.field.dtype == np.complex128
    v = metaii.view(eia_or_scene=r, retina=32)
    assert is_handed_over(v.image) and v.image.shape == (3, 32, 32)
    # A copy made by numpy owns its data: the check can fail.
    assert not is_handed_over(r.eia.copy())


def test_the_rcwa_sweep_equals_a_loop_of_single_solves():
    widths = np.array([0.0, 90e-9, 180e-9, 300e-9])
    wavelengths = np.array([460e-9, 547e-9, 630e-9])
    s = metaii.rcwa.sweep(widths, wavelengths, harmonics=25)
    assert s.t00.shape == (3, 4) and s.t00.dtype == np.complex128 and s.t00_power.shape == (3, 4)
    for i, lam in enumerate(wavelengths):
        for j, w in enumerate(widths):
            one = metaii.rcwa.solve(w, lam, harmonics=25)
            assert s.t00[i, j] == one.t00 and s.t00_power[i, j] == one.t00_power
    assert np.allclose(s.r_total + s.t_total, 1.0, atol=1e-9)  # lossless cell
    assert np.array_equal(s.widths_m, widths) and np.array_equal(s.wavelengths_m, wavelengths)


def test_parallel_and_sequential_calls_agree():
    a = metaii.rcwa.sweep([50e-9, 150e-9], [547e-9], harmonics=9, parallel=True)
    b = metaii.rcwa.sweep([50e-9, 150e-9], [547e-9], harmonics=9, parallel=False)
    assert np.array_equal(a.t00, b.t00)
    assert np.array_equal(metaii.render(parallel=False).eia, metaii.render(parallel=True).eia)


def test_quantities_take_si_floats_or_unit_text():
    a = metaii.rcwa.solve("0.2um", "547nm", harmonics=9)
    b = metaii.rcwa.solve(200e-9, 547e-9, harmonics=9)
    assert a.to_dict()["t00_re"] == b.to_dict()["t00_re"]
    assert metaii.quantity("z", "-36.25mm") == pytest.approx(-36.25e-3, rel=1e-15)
    assert metaii.quantity("angle", "1deg", "angle") == pytest.approx(np.pi / 180, rel=1e-15)
