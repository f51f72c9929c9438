"""to_xarray(): named coordinates with units (xarray is optional; the suite installs it)."""

import numpy as np
import pytest

import metaii

xr = pytest.importorskip("xarray")


def test_fig2_to_xarray_names_coordinates_with_units():
    f = metaii.fig2(z_samples=21, wavelengths=["547nm"])
    ds = f.to_xarray()
    assert ds["yz_maps"].dims == ("lens", "z", "y")
    assert ds["z"].attrs["units"] == "m" and np.array_equal(ds["z"].values, f.z_m)
    assert ds["mtf_x"].dims == ("frequency",) and ds["frequency"].attrs["units"] == "1/m"
    assert ds.attrs["focal_length_m"] == f.focal_length_m


def test_sweep_to_xarray_selects_by_wavelength_and_width():
    s = metaii.rcwa.sweep([0.0, 100e-9, 200e-9], [460e-9, 630e-9], harmonics=9)
    ds = s.to_xarray()
    assert ds["t00"].sel(wavelength=630e-9, width=100e-9).item() == s.t00[1, 1]
    assert ds["phase_rad"].attrs["units"] == "rad"


def test_view_to_xarray_has_angles_in_radians():
    v = metaii.view(retina=32)
    da = v.to_xarray()["image"]
    assert da.dims == ("channel", "psi_y", "psi_x") and da["psi_x"].attrs["units"] == "rad"
    assert np.isclose(float(da["psi_x"][1] - da["psi_x"][0]), v.retina["pitch_rad"])


def test_focus_cue_to_xarray_stacks_the_cases_with_their_accommodation():
    cue = metaii.focus_cue("real", retina=48)
    da = cue.to_xarray()["images"]
    assert da.dims == ("case", "channel", "psi_y", "psi_x") and da.shape[0] == len(cue.cases)
    assert da["accommodation_z"].attrs["units"] == "m"
    assert float(da["accommodation_z"][0]) == cue.cases[0]["accommodation_z_m"]
    assert np.array_equal(da.isel(case=1).values, cue.images[1])
