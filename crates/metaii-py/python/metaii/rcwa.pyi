import os
from typing import Any, List, Literal, Sequence, Union

import numpy as np
import numpy.typing as npt

from . import Report

Q = Union[float, str]
Index = Union[float, str, os.PathLike[str]]

class Cell(Report):
    @property
    def t00(self) -> complex: ...
    t00_power: float
    phase_rad: float
    phase_wrapped_rad: float
    r_total: float
    t_total: float
    orders: int
    pillar_nk: List[float]
    substrate_n: float

class Sweep(Report):
    t00: npt.NDArray[np.complex128]
    t00_power: npt.NDArray[np.float64]
    phase_rad: npt.NDArray[np.float64]
    r_total: npt.NDArray[np.float64]
    t_total: npt.NDArray[np.float64]
    widths_m: npt.NDArray[np.float64]
    wavelengths_m: npt.NDArray[np.float64]
    orders: int

def solve(
    width: Q = ...,
    wavelength: Q = ...,
    *,
    period: Q = ...,
    height: Q = ...,
    shape: Literal["square", "circle"] = ...,
    n_pillar: Index = ...,
    n_substrate: Index = ...,
    harmonics: int = ...,
    factorization: Literal["li", "laurent"] = ...,
    parallel: bool = False,
) -> Cell: ...
def sweep(
    widths: Union[Sequence[Q], npt.NDArray[np.float64]],
    wavelengths: Union[Sequence[Q], npt.NDArray[np.float64]],
    *,
    period: Q = ...,
    height: Q = ...,
    shape: Literal["square", "circle"] = ...,
    n_pillar: Index = ...,
    n_substrate: Index = ...,
    harmonics: int = ...,
    factorization: Literal["li", "laurent"] = ...,
    parallel: bool = True,
) -> Sweep: ...
