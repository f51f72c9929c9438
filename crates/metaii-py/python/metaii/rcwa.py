"""One nanopillar cell by RCWA (the Fourier modal method of metaii's Rust engine; docs/rcwa.md).

Light comes from the substrate at normal incidence, x-polarised, through one pillar layer into air. ``t00`` is
the zero-order transmitted x field per unit incident field; the phase is ``arg(t00)`` against the empty cell,
positive = more delay (``exp(-i omega t)``), unwrapped along widths from 0. Defaults are the paper's cell
(416 nm period, 500 nm of n = 1.9 resin on n = 1.46 glass, 97 harmonics, Li's factorisation). ``n_pillar`` and
``n_substrate`` take a number, a shipped material's name (``"imprint-resin"``, ``"fused-silica"``, ...) or a
refractiveindex.info YAML file, each taken at the wavelength.
"""

from __future__ import annotations

from typing import Any, Sequence

import numpy as np

from . import _native
from ._report import _UNSET, Report, choice, index, integer, quantities, quantity, request

__all__ = ["Cell", "Sweep", "solve", "sweep"]


class Cell(Report):
    """One solved cell, as ``metaii rcwa --json``: ``t00`` (complex), ``t00_power``, ``phase_rad``,
    ``phase_wrapped_rad``, ``r_total``, ``t_total``, ``orders``."""

    @property
    def t00(self) -> complex:
        """The zero-order transmitted x field per unit incident field."""
        d = self._data()
        return complex(d["t00_re"], d["t00_im"])


class Sweep(Report):
    """A cell swept over widths and wavelengths: ``t00`` (complex128), ``t00_power``, ``phase_rad``,
    ``r_total``, ``t_total``, each of shape (len(wavelengths), len(widths)); ``widths_m``, ``wavelengths_m``."""

    def to_xarray(self):
        from . import _cell_dataset

        return _cell_dataset(self, self.widths_m, self.wavelengths_m)


def _cell(period, height, shape, n_pillar, n_substrate, harmonics, factorization) -> dict:
    return dict(
        period=quantity("period", period),
        height=quantity("height", height),
        shape=choice("shape", shape, ("square", "circle")),
        n_pillar=index("n_pillar", n_pillar),
        n_substrate=index("n_substrate", n_substrate),
        harmonics=integer("harmonics", harmonics),
        factorization=choice("factorization", factorization, ("li", "laurent")),
    )


def solve(
    width: Any = _UNSET,
    wavelength: Any = _UNSET,
    *,
    period: Any = _UNSET,
    height: Any = _UNSET,
    shape: str = _UNSET,
    n_pillar: Any = _UNSET,
    n_substrate: Any = _UNSET,
    harmonics: int = _UNSET,
    factorization: str = _UNSET,
    parallel: bool = False,
) -> Cell:
    """Solve one cell of pillar ``width`` (m, 0 to the period) at ``wavelength`` (m), as ``metaii rcwa``.

    The phase is unwrapped along 8 widths from 0 (64 near a resonance), solved in parallel when ``parallel``.
    """
    req = request(
        width=quantity("width", width),
        wavelength=quantity("wavelength", wavelength),
        **_cell(period, height, shape, n_pillar, n_substrate, harmonics, factorization),
    )
    return Cell(_native.rcwa_solve(req, bool(parallel)))


def sweep(
    widths: Sequence[Any],
    wavelengths: Sequence[Any],
    *,
    period: Any = _UNSET,
    height: Any = _UNSET,
    shape: str = _UNSET,
    n_pillar: Any = _UNSET,
    n_substrate: Any = _UNSET,
    harmonics: int = _UNSET,
    factorization: str = _UNSET,
    parallel: bool = True,
) -> Sweep:
    """Solve the cell at every width (m, strictly increasing, 0 to the period) and wavelength (m), widths in
    parallel on one solver as ``metaii library`` does. Each ``t00[i, j]`` equals ``solve(widths[j],
    wavelengths[i]).t00`` bit for bit."""
    ws = quantities("widths", np.asarray(widths, dtype=float).ravel() if isinstance(widths, np.ndarray) else widths)
    ls = quantities("wavelengths", np.asarray(wavelengths, dtype=float).ravel() if isinstance(wavelengths, np.ndarray) else wavelengths)
    req = request(widths=ws, wavelengths=ls, **_cell(period, height, shape, n_pillar, n_substrate, harmonics, factorization))
    text, arrays = _native.rcwa_sweep(req, bool(parallel))
    r = Sweep(text, arrays)
    r._arrays["widths_m"] = np.asarray(r._data()["widths_m"])
    r._arrays["wavelengths_m"] = np.asarray(r._data()["wavelengths_m"])
    return r
