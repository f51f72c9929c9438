"""metaii: metalens-array integral-imaging near-eye displays, from Python.

The engine is Rust (the ``metaii-api`` library that the ``metaii`` program also calls); this package hands it
requests and gets back reports with numpy arrays. Every quantity is in SI units (metres, radians) and can also
be given as the command-line program's unit text (``"547nm"``, ``"0.5deg"``). A report's ``to_dict()`` is the
JSON ``metaii ... --json`` prints, bit for bit; its keys are also attributes, and its arrays are numpy arrays
handed over without a copy. Bad input raises ``ValueError`` with the CLI's one-line message; a failure of the
work raises ``RuntimeError``. Long calls release the GIL and answer Ctrl-C within a tenth of a second.

>>> import metaii
>>> sys = metaii.System.load("paper-real")
>>> round(sys.cdp_z_m * 1e3, 2)       # the central depth plane, 36.25 mm behind the array
-36.25

Functions: :class:`System`, :func:`fig2`, :func:`propagate`, :mod:`metaii.rcwa` (``solve``, ``sweep``),
:func:`library`, :func:`render`, :func:`view`, :func:`focus_cue`, :func:`resolution`. docs/python.md has the
guide and the measured overheads.
"""

from __future__ import annotations

import os
from typing import Any, List, Optional, Sequence, Tuple, Union

import numpy as np

from . import _native
from ._report import (
    _UNSET,
    Report,
    choice,
    da,
    index,
    integer,
    number,
    path_arg,
    quantities,
    quantity,
    request,
    system_spec,
    xarray,
)

__all__ = [
    "System",
    "Report",
    "Fig2",
    "Propagation",
    "Library",
    "Render",
    "View",
    "FocusCue",
    "Resolution",
    "FieldDesign",
    "PillarsDesign",
    "BifocalDesign",
    "fig2",
    "propagate",
    "rcwa",
    "sweep",
    "library",
    "render",
    "view",
    "focus_cue",
    "resolution",
    "design_field",
    "design_pillars",
    "design_bifocal",
    "quantity",
    "BUILTIN_SYSTEMS",
]

__version__ = "0.1.0"

#: The built-in display systems (``System.load`` takes these names, or a TOML file's path).
BUILTIN_SYSTEMS: Tuple[str, ...] = tuple(_native.builtin_systems())

PathLike = Union[str, "os.PathLike[str]"]


class System(Report):
    """A display system (panel, metalens array, gap, eye) and every value derived from it.

    Load one with :meth:`System.load`; pass it as ``system=`` to the other calls. The derived values are the
    attributes of ``metaii system --json``: ``cdp_z_m``, ``fov_rad``, ``focal_length_m``, ``eyebox_m``,
    ``pixels_per_degree``, ``depth_of_field_m``, ``lut_bytes``, ``warnings`` and the rest (``to_dict()``).
    """

    def __init__(self, json_text: str, spec: str) -> None:
        super().__init__(json_text)
        self._spec = spec

    @classmethod
    def load(cls, system: PathLike = "paper-real", *, layers: int = 8) -> "System":
        """Load a built-in system by name (``"paper-real"``, ``"paper-ar"``) or a system TOML file.

        ``layers`` (1 to 64) sizes the look-up table reported in ``lut_bytes``.
        """
        spec = path_arg("system", system)
        text = _native.system(request(system=spec, layers=integer("layers", layers)))
        return cls(text, spec)

    @property
    def spec(self) -> str:
        """The name or path this system was loaded from (what the other calls are given)."""
        return self._spec

    def __repr__(self) -> str:
        d = self._data()
        return f"<System {d['system']!r} from {d['source']}: f {d['focal_length_m'] * 1e3:.3f} mm, gap {d['gap_m'] * 1e3:.3f} mm, {d['mode']} CDP>"


class Fig2(Report):
    """The paper's Fig. 2: one metalens of the array simulated end to end.

    Arrays: ``yz_maps`` (lens, z, y) normalised intensity of every lens, with ``z_m`` and ``y_m``;
    ``focal_plane`` (y, x) at the focus on ``window_m``; ``x_section`` on ``window_m``; the MTF ``mtf_x``
    against ``mtf_freq_per_m`` with the diffraction limits ``mtf_limit_square`` and ``mtf_limit_diagonal``;
    the on-axis curve ``on_axis`` on ``z_m``; ``dispersion``, one dict per wavelength (``wavelength_m``,
    ``z_m``, ``on_axis``). Scalars (``focal_length_m``, ``fwhm_x_m``, ``dof_m``, ``strehl``, ...) as in
    ``metaii fig2 --json``.
    """

    def to_xarray(self):
        xr = xarray()
        a = self._arrays
        lenses = np.arange(a["yz_maps"].shape[0])
        coords_yz = {"lens": (lenses, "1"), "z": (a["z_m"], "m"), "y": (a["y_m"], "m")}
        w = a["window_m"]
        return xr.Dataset(
            {
                "yz_maps": da(xr, a["yz_maps"], ("lens", "z", "y"), coords_yz, "normalised intensity"),
                "focal_plane": da(xr, a["focal_plane"], ("y_window", "x_window"), {"y_window": (w, "m"), "x_window": (w, "m")}, "normalised intensity"),
                "x_section": da(xr, a["x_section"], ("x_window",), {"x_window": (w, "m")}, "normalised intensity"),
                "on_axis": da(xr, a["on_axis"], ("z",), {"z": (a["z_m"], "m")}, "normalised intensity"),
                "mtf_x": da(xr, a["mtf_x"], ("frequency",), {"frequency": (a["mtf_freq_per_m"], "1/m")}, "1"),
                "mtf_limit_square": da(xr, a["mtf_limit_square"], ("frequency",), {"frequency": (a["mtf_freq_per_m"], "1/m")}, "1"),
            },
            attrs={"wavelength_m": self.wavelength_m, "focal_length_m": self.focal_length_m},
        )


def fig2(
    system: Any = None,
    lens: str = "ideal",
    *,
    levels: int = _UNSET,
    library: Optional[PathLike] = _UNSET,
    n_pillar: Any = _UNSET,
    n_substrate: Any = _UNSET,
    wavelengths: Sequence[Any] = _UNSET,
    focal_sigma: float = _UNSET,
    phase_sigma: float = _UNSET,
    seed: int = _UNSET,
    z_min: Any = _UNSET,
    z_max: Any = _UNSET,
    z_samples: int = _UNSET,
    fine: bool = _UNSET,
    field_angle: Any = _UNSET,
    field_azimuth: Any = _UNSET,
    parallel: bool = True,
) -> Fig2:
    """Simulate the system's metalens array (the paper's Fig. 2), as ``metaii fig2``.

    ``lens``: ``"ideal"`` (continuous hyperbolic phase), ``"quantized"`` (``levels`` phase levels per 416 nm
    cell) or ``"library"`` (each cell one of ``levels`` RCWA pillars; ``library`` a CSV from ``metaii
    library``). ``n_pillar``/``n_substrate`` (a number, a material's name or a YAML file) replace the system's
    ``[metasurface]`` indices of the RCWA library. ``wavelengths`` (m) of the dispersion study; ``focal_sigma`` (relative) and ``phase_sigma``
    (rad) the seeded fabrication variation; ``z_min``/``z_max`` (m) the axial range; ``fine`` the accurate
    settings (about 10x the time). ``field_angle`` (rad, or ``"10deg"``; 0 to 60 deg) and ``field_azimuth``
    the field point: the lenses lit by that plane wave and measured along its chief ray.
    ``parallel=False`` runs on one thread (same results).
    """
    req = request(
        system=system_spec(system),
        lens=choice("lens", lens, ("ideal", "quantized", "library")),
        levels=integer("levels", levels),
        library=path_arg("library", library),
        n_pillar=index("n_pillar", n_pillar),
        n_substrate=index("n_substrate", n_substrate),
        wavelengths=quantities("wavelengths", wavelengths),
        focal_sigma=number("focal_sigma", focal_sigma),
        phase_sigma=quantity("phase_sigma", phase_sigma, "angle"),
        seed=integer("seed", seed),
        z_min=quantity("z_min", z_min),
        z_max=quantity("z_max", z_max),
        z_samples=integer("z_samples", z_samples),
        fine=_flag("fine", fine),
        field_angle=quantity("field_angle", field_angle, "angle"),
        field_azimuth=quantity("field_azimuth", field_azimuth, "angle"),
    )
    text, arrays = _native.fig2(req, bool(parallel))
    return Fig2(text, arrays)


def _flag(name: str, v: Any) -> Any:
    if v is _UNSET or isinstance(v, (bool, np.bool_)):
        return v if v is _UNSET else bool(v)
    raise ValueError(f"{name}: expected True or False, got {v!r}")


class Propagation(Report):
    """A propagated field: ``field`` (complex128, on the input's grid) and the plan, with its reasoning.

    ``method`` is the method used, ``plan`` the planner's plan (``explanation``: one line per decision),
    ``validity`` the method's criterion at this field and distance, ``warnings`` where the result is doubtful.
    """

    @property
    def explanation(self) -> List[str]:
        """The planner's reasons, one line per decision."""
        return list(self._data()["plan"]["explanation"])

    def to_xarray(self):
        xr = xarray()
        f = self._arrays["field"]
        dx, dy = self.pitch_m
        ny, nx = f.shape
        x = (np.arange(nx) - nx // 2) * dx
        y = (np.arange(ny) - ny // 2) * dy
        return xr.Dataset({"field": da(xr, f, ("y", "x"), {"y": (y, "m"), "x": (x, "m")}, "field per unit input field")}, attrs={"z_m": self.z_m, "wavelength_m": self.wavelength_m})


def propagate(field: np.ndarray, pitch: Any, wavelength: Any, z: Any, method: str = "auto", *, parallel: bool = True) -> Propagation:
    """Propagate a sampled complex field by ``z`` in vacuum; the output is on the input's grid.

    ``field``: a 2-D complex128 array ``(ny, nx)`` in any memory layout, sample ``(r, c)`` at
    ``((c - nx // 2) dx, (r - ny // 2) dy)``. ``pitch``: ``dx`` or ``(dx, dy)`` (m). ``wavelength``, ``z``: m.
    ``method``: ``"auto"`` (the planner's choice from the field's measured bandwidth: the band-limited angular
    spectrum of Matsushima & Shimobaba 2009, or the Fresnel impulse response where its padding would not fit),
    ``"asm"`` or ``"fresnel"`` (forced, at the planner's padding; warned when the method's criterion fails).
    """
    if isinstance(pitch, (tuple, list)):
        if len(pitch) != 2:
            raise ValueError(f"pitch: expected dx or (dx, dy), got {pitch!r}")
        dx, dy = quantity("pitch[0]", pitch[0]), quantity("pitch[1]", pitch[1])
    else:
        dx = dy = quantity("pitch", pitch)
    text, out = _native.propagate_field(
        field, dx, dy, quantity("wavelength", wavelength), quantity("z", z), choice("method", method, ("auto", "asm", "angular-spectrum", "fresnel")), bool(parallel)
    )
    return Propagation(text, {"field": out})


class Library(Report):
    """The pillar library (``metaii library``): arrays ``width_m`` and, shaped (wavelengths, widths), ``t00``,
    ``t_rel`` (against the empty cell), ``phase_rad`` (unwrapped), ``t00_power``, ``t_total``, ``r_total``; the
    discrete pillar set is ``set``."""

    def to_xarray(self):
        return _cell_dataset(self, self._arrays["width_m"], self.wavelengths_m)


def _cell_dataset(report: Report, widths, wavelengths):
    xr = xarray()
    coords = {"wavelength": (np.asarray(wavelengths), "m"), "width": (np.asarray(widths), "m")}
    units = {"t00": "field per unit incident field", "t_rel": "1", "phase_rad": "rad", "t00_power": "1", "t_total": "1", "r_total": "1"}
    arrays = {k: da(xr, v, ("wavelength", "width"), coords, units[k]) for k, v in report._arrays.items() if k in units}
    return xr.Dataset(arrays)


def library(
    *,
    period: Any = _UNSET,
    height: Any = _UNSET,
    n_pillar: Any = _UNSET,
    n_substrate: Any = _UNSET,
    shape: str = _UNSET,
    gap: Any = _UNSET,
    widths: int = _UNSET,
    wavelengths: Sequence[Any] = _UNSET,
    harmonics: int = _UNSET,
    levels: int = _UNSET,
    factorization: str = _UNSET,
    parallel: bool = True,
) -> Library:
    """Build the pillar library, as ``metaii library``: ``widths`` widths from 0 to ``period - gap`` solved by
    RCWA at each of ``wavelengths`` (m), and the ``levels``-pillar set. Defaults are the CLI's (the paper's
    cell: 500 nm of n = 1.9 on n = 1.46, 64 widths, 197 harmonics). ``n_pillar``/``n_substrate``: a number, a
    material's name or a YAML file."""
    req = request(
        period=quantity("period", period),
        height=quantity("height", height),
        n_pillar=index("n_pillar", n_pillar),
        n_substrate=index("n_substrate", n_substrate),
        shape=choice("shape", shape, ("square", "circle")),
        gap=quantity("gap", gap),
        widths=integer("widths", widths),
        wavelengths=quantities("wavelengths", wavelengths),
        harmonics=integer("harmonics", harmonics),
        levels=integer("levels", levels),
        factorization=choice("factorization", factorization, ("li", "laurent")),
    )
    text, arrays = _native.pillar_library(req, bool(parallel))
    return Library(text, arrays)


class Render(Report):
    """An elemental image array: ``eia`` (Ny, Nx, 3) uint8, row 0 at the top (also ``image``); timings
    ``lut_build_s`` and ``render_s``; ``warnings``."""

    @property
    def eia(self) -> np.ndarray:
        """The elemental image array (Ny, Nx, 3) uint8."""
        return self._arrays["image"]

    def to_xarray(self):
        xr = xarray()
        img = self._arrays["image"]
        ny, nx, _ = img.shape
        return xr.Dataset({"eia": xr.DataArray(img, dims=("row", "column", "channel"), coords={"channel": ["R", "G", "B"]}, attrs={"units": "8-bit sRGB code value"})})


def _layers(layers: Any) -> list:
    out = []
    try:
        items = list(layers)
    except TypeError:
        raise ValueError(f"layers: expected a list of (image, z, pitch) tuples, got {layers!r}") from None
    for i, item in enumerate(items):
        if isinstance(item, dict):
            try:
                img, z, pitch = item["image"], item["z"], item["pitch"]
            except KeyError as e:
                raise ValueError(f"layers[{i}]: expected keys image, z and pitch, missing {e}") from None
        else:
            try:
                img, z, pitch = item
            except (TypeError, ValueError):
                raise ValueError(f"layers[{i}]: expected an (image, z, pitch) tuple") from None
        auto = pitch is None or (isinstance(pitch, str) and pitch == "auto")
        out.append((img, quantity(f"layers[{i}] z", z), None if auto else quantity(f"layers[{i}] pitch", pitch)))
    return out


def render(
    system: Any = None,
    layers: Any = None,
    *,
    scene: Optional[PathLike] = None,
    method: str = _UNSET,
    rays: int = _UNSET,
    shift: Tuple[Any, Any] = _UNSET,
    rotation: Any = _UNSET,
    parallel: bool = True,
) -> Render:
    """Render an elemental image array, as ``metaii render``.

    The scene is ``layers``, a list of ``(image, z, pitch)`` (image an (H, W, 3) uint8 array in any layout, row
    0 at the top; ``z`` the signed depth from the array, m, negative behind it; ``pitch`` the voxel pitch, m, or
    ``"auto"``, the scene files' rule: the panel's pixel pitch magnified to the layer, ``pixel_pitch |z| / gap``),
    or ``scene``, a scene TOML file or built-in name (``"paper-real"``, ``"paper-ar"``, ``"bench8"``); neither
    is the paper's real-mode scene. ``method``: ``auto``, ``lut``, ``separable``, ``viewpoint``,
    ``thin-lens``, ``thin-lens-rays``. ``shift`` (m, m) and ``rotation`` (rad) calibrate the array.
    """
    if layers is not None and scene is not None:
        raise ValueError("layers/scene: give one, not both")
    cal = {}
    if shift is not _UNSET:
        try:
            sx, sy = shift
        except (TypeError, ValueError):
            raise ValueError(f"shift: expected (dx, dy), got {shift!r}") from None
        cal["shift"] = [quantity("shift[0]", sx), quantity("shift[1]", sy)]
    if rotation is not _UNSET:
        cal["rotation"] = quantity("rotation", rotation, "angle")
    req = request(
        system=system_spec(system),
        scene=path_arg("scene", scene) if scene is not None else _UNSET,
        method=choice("method", method, ("auto", "lut", "separable", "viewpoint", "thin-lens", "thin-lens-rays")),
        rays=integer("rays", rays),
        calibration=cal if cal else _UNSET,
    )
    text, image = _native.render(req, None if layers is None else _layers(layers), bool(parallel))
    return Render(text, {"image": image})


def _psf(psf: Any, levels: Any, psf_pitch: Any) -> Any:
    if psf is _UNSET:
        return psf
    if psf in ("wave", "geometric"):
        return psf
    if psf in ("quantized", "pillars"):
        return {psf: {"levels": integer("levels", 8 if levels is _UNSET else levels)}}
    if isinstance(psf, (str, os.PathLike)) and str(psf).lower().endswith((".npy", ".png")):
        return {"measured": {"path": os.fspath(psf), "pitch": quantity("psf_pitch", None if psf_pitch is _UNSET else psf_pitch)}}
    raise ValueError(f"psf: expected `wave`, `geometric`, `quantized`, `pillars`, or a .npy or .png file, got {psf!r}")


def _optics(pupil: Any, retina: Any, field: Any, psf: Any, levels: Any, psf_pitch: Any) -> Any:
    o = {
        k: v
        for k, v in {
            "pupil": quantity("pupil", pupil),
            "retina": integer("retina", retina),
            "field": quantity("field", field, "angle"),
            "psf": _psf(psf, levels, psf_pitch),
        }.items()
        if v is not _UNSET
    }
    return o if o else _UNSET


class View(Report):
    """A retinal image: ``image`` (3, n, n) linear irradiance, channels R, G, B, row 0 at the top, column ``j`` at
    camera angle ``(j - n / 2 + 1 / 2) * retina['pitch_rad']`` (an in-focus white layer peaks at 1); per-channel
    ``diagnostics``; ``warnings`` where the fast method leaves its tested region."""

    def to_xarray(self):
        xr = xarray()
        img = self._arrays["image"]
        n = img.shape[1]
        ang = (np.arange(n) - n / 2 + 0.5) * self.retina["pitch_rad"]
        arr = xr.DataArray(img, dims=("channel", "psi_y", "psi_x"), coords={"channel": ["R", "G", "B"], "psi_y": ("psi_y", -ang, {"units": "rad"}), "psi_x": ("psi_x", ang, {"units": "rad"})}, attrs={"units": "irradiance relative to an in-focus white layer"})
        return xr.Dataset({"image": arr})


def view(
    system: Any = None,
    eia_or_scene: Any = "paper-real",
    *,
    focus: Any = _UNSET,
    angle: Any = _UNSET,
    method: str = _UNSET,
    rays: int = _UNSET,
    pupil: Any = _UNSET,
    retina: int = _UNSET,
    field: Any = _UNSET,
    psf: Any = _UNSET,
    levels: int = _UNSET,
    psf_pitch: Any = _UNSET,
    parallel: bool = True,
) -> View:
    """Form the retinal image of an eye looking through the array, as ``metaii view``.

    ``eia_or_scene``: an elemental image array ((Ny, Nx, 3) uint8, the panel's size, from :func:`render`) or a
    scene (TOML file or built-in name), rendered first. ``focus``: the signed z the eye accommodates to (m; the
    default is the paper's -36.25 mm CDP; ``None`` a relaxed eye). ``angle``: the eye's rotation about y (rad).
    ``method``: ``fast`` or ``reference`` (ray-sampled, slow). ``pupil`` (m), ``retina`` samples per side,
    ``field`` (rad) spanned, ``psf``: ``wave``, ``geometric``, ``quantized`` or ``pillars`` (``levels``) or a measured .npy /
    .png PSF with its ``psf_pitch`` (m).
    """
    eia = None
    scene = _UNSET
    if isinstance(eia_or_scene, np.ndarray):
        eia = eia_or_scene
    elif isinstance(eia_or_scene, Render):
        eia = eia_or_scene.eia
    else:
        scene = path_arg("eia_or_scene", eia_or_scene)
    req = request(
        system=system_spec(system),
        scene=scene,
        focus=quantity("focus", focus),
        angle=quantity("angle", angle, "angle"),
        method=choice("method", method, ("fast", "reference")),
        rays=integer("rays", rays),
        optics=_optics(pupil, retina, field, psf, levels, psf_pitch),
    )
    text, image = _native.view(req, eia, bool(parallel))
    return View(text, {"image": image})


class FocusCue(Report):
    """The paper's focus-cue and parallax experiment: ``cases`` (each glyph's sharpness and centroid),
    ``parallax_predicted_rad``, ``parallax_simulated_rad``, ``parallax_by_pupil``; ``images``, each case's
    retinal image (3, n, n) in the order of ``cases``."""

    @property
    def images(self) -> List[np.ndarray]:
        """Each case's retinal image (3, n, n), in the order of ``cases``."""
        return list(self._arrays["images"])

    def to_xarray(self):
        xr = xarray()
        imgs = self._arrays["images"]
        n = imgs[0].shape[1]
        ang = (np.arange(n) - n / 2 + 0.5) * self.retina["pitch_rad"]
        cases = self._data()["cases"]
        arr = xr.DataArray(
            np.stack(imgs),
            dims=("case", "channel", "psi_y", "psi_x"),
            coords={
                "case": np.arange(len(cases)),
                "accommodation_z": ("case", [c["accommodation_z_m"] for c in cases], {"units": "m"}),
                "view_angle": ("case", [c["view_angle_rad"] for c in cases], {"units": "rad"}),
                "channel": ["R", "G", "B"],
                "psi_y": ("psi_y", -ang, {"units": "rad"}),
                "psi_x": ("psi_x", ang, {"units": "rad"}),
            },
            attrs={"units": "irradiance relative to an in-focus white layer"},
        )
        return xr.Dataset({"images": arr})


def focus_cue(
    mode: str = "real",
    *,
    system: Any = None,
    scene: Optional[PathLike] = None,
    angles: Sequence[Any] = _UNSET,
    pupils: Sequence[Any] = _UNSET,
    pupil: Any = _UNSET,
    retina: int = _UNSET,
    field: Any = _UNSET,
    psf: Any = _UNSET,
    levels: int = _UNSET,
    psf_pitch: Any = _UNSET,
    parallel: bool = True,
) -> FocusCue:
    """The paper's "3" and "D" experiment, as ``metaii focus-cue``: ``mode`` ``real`` or ``ar``; ``angles`` (rad)
    the view angles; ``pupils`` (m) the parallax-against-pupil sweep; the optics as :func:`view`."""
    req = request(
        mode=choice("mode", mode, ("real", "ar")),
        system=system_spec(system),
        scene=path_arg("scene", scene) if scene is not None else _UNSET,
        angles=quantities("angles", angles, "angle"),
        pupils=quantities("pupils", pupils),
        optics=_optics(pupil, retina, field, psf, levels, psf_pitch),
    )
    text, images = _native.focus_cue(req, bool(parallel))
    return FocusCue(text, {"images": images})


class Resolution(Report):
    """The ring target, through-focus modulation and eyebox (``metaii resolution``); ``image`` is the ring
    target's retinal image (the ``rings`` entry's)."""


def resolution(system: Any = None, *, ring_z: Any = _UNSET, ring_width: Any = _UNSET, cycles_per_degree: float = _UNSET, parallel: bool = True) -> Resolution:
    """The paper's resolution experiments, as ``metaii resolution``: the ring target at ``ring_z`` (m, signed)
    with rings ``ring_width`` (m) wide, the through-focus grating at ``cycles_per_degree``, and the eyebox."""
    req = request(system=system_spec(system), ring_z=quantity("ring_z", ring_z), ring_width=quantity("ring_width", ring_width), cycles_per_degree=number("cycles_per_degree", cycles_per_degree))
    text, image = _native.resolution(req, bool(parallel))
    return Resolution(text, {"image": image})


class FieldDesign(Report):
    """A field-corrected edge lens (``metaii design field``): ``phase`` and ``phase_before`` are the optimised
    and the paper's hyperbolic phase per lattice cell (rad, row 0 at the bottom); ``pillar_levels`` and
    ``pillar_levels_before`` their pillar levels (uint8, 255 outside, as ``design.gds`` draws the optimised lens);
    ``points``, ``sweep`` and ``history`` as in the JSON."""


def design_field(
    system: Any = None,
    *,
    angle: Any = _UNSET,
    pupil_points: int = _UNSET,
    iterations: int = _UNSET,
    levels: int = _UNSET,
    sweep: int = _UNSET,
    parallel: bool = True,
) -> FieldDesign:
    """The lens at the array's edge (or at chief-ray ``angle``, rad, along x) with its phase optimised by the
    adjoint gradient for ``pupil_points`` (1 or 5) directions of the pupil, as ``metaii design field``."""
    req = request(
        system=system_spec(system),
        angle=quantity("angle", angle, "angle"),
        pupil_points=integer("pupil_points", pupil_points),
        iterations=integer("iterations", iterations),
        levels=integer("levels", levels),
        sweep=integer("sweep", sweep),
    )
    text, after, before, levels, levels_before = _native.design_field(req, bool(parallel))
    return FieldDesign(text, {"phase": after, "phase_before": before, "pillar_levels": levels, "pillar_levels_before": levels_before})


class PillarsDesign(Report):
    """RGB-aware pillar choice (``metaii design pillars``): ``pillar_levels`` and ``pillar_levels_before`` are the
    optimised and the nearest-phase level of every lattice cell (uint8, 255 outside, row 0 at the bottom)."""


def design_pillars(system: Any = None, *, library: Any = None, levels: int = _UNSET, iterations: int = _UNSET, parallel: bool = True) -> PillarsDesign:
    """Every cell's pillar chosen for the mean focal efficiency at 460, 547 and 630 nm, warm-started from the
    nearest-phase rule, as ``metaii design pillars``; ``library`` a CSV path (default: RCWA of the paper's cell)."""
    req = request(
        system=system_spec(system),
        library=path_arg("library", library) if library is not None else _UNSET,
        levels=integer("levels", levels),
        iterations=integer("iterations", iterations),
    )
    text, after, before = _native.design_pillars(req, bool(parallel))
    return PillarsDesign(text, {"pillar_levels": after, "pillar_levels_before": before})


class BifocalDesign(Report):
    """A polarisation-multiplexed bifocal array (``metaii design bifocal``): ``pillar_wx`` and ``pillar_wy`` are
    the chosen rectangle's widths per lattice cell (m, NaN outside, row 0 at the bottom); ``single``,
    ``bifocal``, ``realised`` and ``by_threshold`` as in the JSON."""


def design_bifocal(
    system: Any = None,
    *,
    candidates: Any = _UNSET,
    focal_lengths: Any = _UNSET,
    scan: Any = _UNSET,
    cycles_per_degree: float = _UNSET,
    threshold: float = _UNSET,
    min_cue_ratio: float = _UNSET,
    retina: int = _UNSET,
    widths: int = _UNSET,
    parallel: bool = True,
) -> BifocalDesign:
    """The bifocal array whose two central depth planes give the widest depth of field that keeps the paper's
    focus cue, as ``metaii design bifocal``: ``candidates`` and ``scan`` are vergences (dioptres from the eye),
    ``focal_lengths`` a pair ``(f_x, f_y)`` to evaluate instead of searching."""
    vergences = lambda name, v: v if v is _UNSET else [number(f"{name}[{i}]", x) for i, x in enumerate(v)]  # noqa: E731
    pair = _UNSET
    if focal_lengths is not _UNSET:
        fl = quantities("focal_lengths", focal_lengths)
        if len(fl) != 2:
            raise ValueError(f"focal_lengths: expected two lengths (f_x, f_y), got {len(fl)}")
        pair = fl
    req = request(
        system=system_spec(system),
        candidates=vergences("candidates", candidates),
        focal_lengths=pair,
        scan=vergences("scan", scan),
        frequency=_UNSET if cycles_per_degree is _UNSET else number("cycles_per_degree", cycles_per_degree) * 180.0 / np.pi,
        threshold=number("threshold", threshold),
        min_cue_ratio=number("min_cue_ratio", min_cue_ratio),
        retina=integer("retina", retina),
        widths=integer("widths", widths),
    )
    text, wx, wy = _native.design_bifocal(req, bool(parallel))
    return BifocalDesign(text, {"pillar_wx": wx, "pillar_wy": wy})


from . import rcwa, sweep  # noqa: E402  (the submodules need the names above)
