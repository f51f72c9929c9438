# Typed stubs of the metaii package (docstrings live in __init__.py). Quantities are SI floats or the CLI's
# unit text ("547nm", "0.5deg"); `Q` below.
import os
from typing import Any, Dict, List, Literal, Optional, Sequence, Tuple, Union

import numpy as np
import numpy.typing as npt

from . import rcwa as rcwa
from . import sweep as sweep

Q = Union[float, str]
PathLike = Union[str, os.PathLike[str]]
# A refractive index: a number, a shipped material's name ("imprint-resin") or a refractiveindex.info YAML file.
Index = Union[float, str, os.PathLike[str]]
SystemArg = Union["System", str, os.PathLike[str], None]

__version__: str
BUILTIN_SYSTEMS: Tuple[str, ...]

def quantity(name: str, value: Any, dim: Literal["length", "angle", "time"] = "length") -> Optional[float]: ...

class Report:
    def to_dict(self) -> Dict[str, Any]: ...
    def to_json(self) -> str: ...
    @property
    def arrays(self) -> Dict[str, Any]: ...
    def to_xarray(self) -> Any: ...
    def __getattr__(self, name: str) -> Any: ...

class System(Report):
    @classmethod
    def load(cls, system: PathLike = "paper-real", *, layers: int = 8) -> System: ...
    @property
    def spec(self) -> str: ...
    system: str
    source: str
    pixel_pitch_m: float
    resolution: List[int]
    lens_pitch_m: float
    lens_count: List[int]
    pixels_per_lens: float
    focal_length_m: float
    design_wavelength_m: float
    gap_m: float
    eye_relief_m: float
    pupil_diameter_m: float
    mode: str
    cdp_z_m: Optional[float]
    cdp_at_infinity: bool
    magnification: Optional[float]
    angular_pixel_rad: float
    fov_rad: float
    angular_resolution_rad: Dict[str, float]
    pixels_per_degree: float
    eyebox_m: float
    viewing_zone_m: float
    depth_of_field_m: List[Optional[float]]
    lut_bytes: int
    warnings: List[str]

class Fig2(Report):
    yz_maps: npt.NDArray[np.float64]
    z_m: npt.NDArray[np.float64]
    y_m: npt.NDArray[np.float64]
    on_axis: npt.NDArray[np.float64]
    window_m: npt.NDArray[np.float64]
    focal_plane: npt.NDArray[np.float64]
    x_section: npt.NDArray[np.float64]
    mtf_freq_per_m: npt.NDArray[np.float64]
    mtf_x: npt.NDArray[np.float64]
    mtf_limit_square: npt.NDArray[np.float64]
    mtf_limit_diagonal: npt.NDArray[np.float64]
    dispersion: List[Dict[str, Any]]
    wavelength_m: float
    field_angle_rad: float
    field_azimuth_rad: float
    chief_ray_point_m: List[float]
    peak_offset_m: List[float]
    design_focal_length_m: float
    focal_length_m: float
    focal_shift_m: float
    fwhm_x_m: float
    fwhm_airy_m: float
    fwhm_theory_m: float
    dof_m: float
    efficiency: Optional[float]
    efficiency_iris: Optional[float]
    efficiency_definitions: Dict[str, str]
    strehl: float
    warnings: List[str]

def fig2(
    system: SystemArg = None,
    lens: Literal["ideal", "quantized", "library"] = "ideal",
    *,
    levels: int = ...,
    library: Optional[PathLike] = ...,
    n_pillar: Index = ...,
    n_substrate: Index = ...,
    wavelengths: Sequence[Q] = ...,
    focal_sigma: float = ...,
    phase_sigma: Q = ...,
    seed: int = ...,
    z_min: Optional[Q] = ...,
    z_max: Optional[Q] = ...,
    z_samples: int = ...,
    fine: bool = ...,
    field_angle: Q = ...,
    field_azimuth: Q = ...,
    parallel: bool = True,
) -> Fig2: ...

class Propagation(Report):
    field: npt.NDArray[np.complex128]
    method: str
    z_m: float
    wavelength_m: float
    pitch_m: List[float]
    bandwidth_per_m: float
    plan: Dict[str, Any]
    validity: str
    warnings: List[str]
    @property
    def explanation(self) -> List[str]: ...

def propagate(
    field: npt.NDArray[np.complex128],
    pitch: Union[Q, Tuple[Q, Q]],
    wavelength: Q,
    z: Q,
    method: Literal["auto", "asm", "angular-spectrum", "fresnel"] = "auto",
    *,
    parallel: bool = True,
) -> Propagation: ...

class Library(Report):
    width_m: npt.NDArray[np.float64]
    t00: npt.NDArray[np.complex128]
    t_rel: npt.NDArray[np.complex128]
    phase_rad: npt.NDArray[np.float64]
    t00_power: npt.NDArray[np.float64]
    t_total: npt.NDArray[np.float64]
    r_total: npt.NDArray[np.float64]
    wavelengths_m: List[float]
    set: Dict[str, Any]

def library(
    *,
    period: Q = ...,
    height: Q = ...,
    n_pillar: Index = ...,
    n_substrate: Index = ...,
    shape: Literal["square", "circle"] = ...,
    gap: Q = ...,
    widths: int = ...,
    wavelengths: Sequence[Q] = ...,
    harmonics: int = ...,
    levels: int = ...,
    factorization: Literal["li", "laurent"] = ...,
    parallel: bool = True,
) -> Library: ...

class Render(Report):
    image: npt.NDArray[np.uint8]
    @property
    def eia(self) -> npt.NDArray[np.uint8]: ...
    method: str
    pixels: int
    layers: int
    lut_bytes: int
    lut_build_s: float
    render_s: float
    seconds: float
    warnings: List[str]

Layer = Union[Tuple[npt.NDArray[np.uint8], Q, Q], Dict[str, Any]]

def render(
    system: SystemArg = None,
    layers: Optional[Sequence[Layer]] = None,
    *,
    scene: Optional[PathLike] = None,
    method: Literal["auto", "lut", "separable", "viewpoint", "thin-lens", "thin-lens-rays"] = ...,
    rays: int = ...,
    shift: Tuple[Q, Q] = ...,
    rotation: Q = ...,
    parallel: bool = True,
) -> Render: ...

class View(Report):
    image: npt.NDArray[np.float64]
    method: str
    focus_z_m: Optional[float]
    vergence_per_m: float
    view_angle_rad: float
    pupil_diameter_m: float
    retina: Dict[str, Any]
    peak: float
    diagnostics: List[Dict[str, Any]]
    warnings: List[str]

def view(
    system: SystemArg = None,
    eia_or_scene: Union[npt.NDArray[np.uint8], Render, PathLike] = "paper-real",
    *,
    focus: Optional[Q] = ...,
    angle: Q = ...,
    method: Literal["fast", "reference"] = ...,
    rays: int = ...,
    pupil: Optional[Q] = ...,
    retina: int = ...,
    field: Optional[Q] = ...,
    psf: Union[Literal["wave", "geometric", "quantized", "pillars"], PathLike] = ...,
    levels: int = ...,
    psf_pitch: Q = ...,
    parallel: bool = True,
) -> View: ...

class FocusCue(Report):
    @property
    def images(self) -> List[npt.NDArray[np.float64]]: ...
    cases: List[Dict[str, Any]]
    parallax_predicted_rad: float
    parallax_simulated_rad: Optional[float]
    parallax_by_pupil: List[Dict[str, Any]]
    warnings: List[str]

def focus_cue(
    mode: Literal["real", "ar"] = "real",
    *,
    system: SystemArg = None,
    scene: Optional[PathLike] = None,
    angles: Sequence[Q] = ...,
    pupils: Sequence[Q] = ...,
    pupil: Optional[Q] = ...,
    retina: int = ...,
    field: Optional[Q] = ...,
    psf: Union[Literal["wave", "geometric", "quantized", "pillars"], PathLike] = ...,
    levels: int = ...,
    psf_pitch: Q = ...,
    parallel: bool = True,
) -> FocusCue: ...

class Resolution(Report):
    image: npt.NDArray[np.float64]
    rings: Dict[str, Any]
    through_focus: Dict[str, Any]
    eyebox: List[Dict[str, Any]]
    system_prediction: Dict[str, Any]

def resolution(
    system: SystemArg = None, *, ring_z: Q = ..., ring_width: Q = ..., cycles_per_degree: float = ..., parallel: bool = True
) -> Resolution: ...

class FieldDesign(Report):
    phase: npt.NDArray[np.float64]
    phase_before: npt.NDArray[np.float64]
    pillar_levels: npt.NDArray[np.uint8]
    pillar_levels_before: npt.NDArray[np.uint8]
    chief_angle_rad: float
    chief_strehl: List[float]
    chief_strehl_quantised: List[float]
    chief_strehl_pillars: List[float]
    width_m: List[float]
    gds: Dict[str, Any]
    points: List[Dict[str, Any]]
    sweep: List[Dict[str, Any]]
    mtf_frequency_per_m: float
    mtf_cycles_per_deg: float
    mtf_limit: List[float]
    sharpness: str
    view: List[Dict[str, Any]]
    view_s: float
    fig2: List[Dict[str, Any]]
    fig2_s: float
    history: List[Dict[str, Any]]
    objective_before: float
    objective_after: float
    goal: str
    stopped: str

def design_field(
    system: SystemArg = None,
    *,
    angle: Q = ...,
    pupil_points: int = ...,
    iterations: int = ...,
    levels: int = ...,
    sweep: int = ...,
    parallel: bool = True,
) -> FieldDesign: ...

class PillarsDesign(Report):
    rule: str
    pillar_levels: npt.NDArray[np.uint8]
    pillar_levels_before: npt.NDArray[np.uint8]
    colours: List[Dict[str, Any]]
    paper_levels: int
    mean_paper: float
    mean_before: float
    mean_after: float
    relative_gain: float
    gain_over_paper: float
    bound: Dict[str, Any]
    cells_changed: int
    history: List[Dict[str, Any]]
    goal: str
    stopped: str
    fig2: List[Dict[str, Any]]
    fig2_s: float
    view: List[Dict[str, Any]]
    view_s: float
    gds: Dict[str, Any]

def design_pillars(
    system: SystemArg = None, *, library: Optional[PathLike] = None, levels: int = ..., iterations: int = ..., parallel: bool = True
) -> PillarsDesign: ...

class BifocalDesign(Report):
    pillar_wx: npt.NDArray[np.float64]
    pillar_wy: npt.NDArray[np.float64]
    single: Dict[str, Any]
    bifocal: Dict[str, Any]
    realised: Dict[str, Any]
    by_threshold: List[Dict[str, Any]]
    dof_ratio: float
    contrast_cost: float
    sensitivity: List[Dict[str, Any]]
    gds: Dict[str, Any]
    goal: str

def design_bifocal(
    system: SystemArg = None,
    *,
    candidates: Sequence[float] = ...,
    focal_lengths: Sequence[Union[float, str]] = ...,
    scan: Sequence[float] = ...,
    cycles_per_degree: float = ...,
    threshold: float = ...,
    min_cue_ratio: float = ...,
    retina: int = ...,
    widths: int = ...,
    parallel: bool = True,
) -> BifocalDesign: ...
