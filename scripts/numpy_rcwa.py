#!/usr/bin/env python3
"""An independent, symmetry-reduced Li-rule RCWA of one nanopillar cell in plain numpy: the baseline of the
speed goal "one solve at 197 orders ... at equal accuracy at least 10x a symmetry-reduced numpy Li-rule code".

**The cell** (metaii's default, docs/rcwa.md "The paper's cell"): square lattice 416 nm; light from glass
(n = 1.46) below, x-polarised, normal incidence, 547 nm; one layer 500 nm tall holding a centred square pillar
of n = 1.9 (side `--width`) in air; air above. Outputs: the zero-order co-polarised transmitted amplitude t00
(x field per unit incident x field, `exp(-i omega t)`), T00, the total T and R, and the phase
arg(t00 / t00_empty) against the same stack with the pillar removed (positive = more delay), as `metaii rcwa`.

**Algorithm** (the same truncated problem as metaii's `metalens_sim::rcwa`, so that the two agree to rounding
at equal truncation):
- Rumpf's formulation (PIER B 35, 241, 2011; `exp(+j omega t)`, wavevectors normalised by k0): `dE/dz = P H`,
  `dH/dz = Q E`, layer modes from `Omega^2 = P Q`, `V = Q W LAM^-1`. Quantities are converted to the toolkit's
  `exp(-i omega t)` by one complex conjugation at the end (exact; the lossless tensor here is real anyway).
- Orders `(m, n)` carry `k = -(m lambda / Lx, n lambda / Ly)`. Two truncations: metaii's circular one (sorted
  by |G|, whole shells only, as S4's NumG: 197 = m^2 + n^2 <= 64) and the square one `|m|, |n| <= M`.
- Li's zigzag rule for the rectangle (Li, JOSA A 14, 2758, 1997, eqs. 41-42): `eps_xx` is, per line y =
  const, the inverse rule along x (`[[1/eps]]^-1` of the 1-D Toeplitz matrix over all |m| <= max |m| of the
  truncation, the same full-width 1-D inverse on every line, as metaii), then Laurent's rule across the lines
  (the band's indicator coefficients along y); `eps_yy` the transpose recipe; no off-diagonal terms; `eps_zz`
  by Laurent's rule, whose inverse enters `P` (Li, JOSA A 13, 1870, 1996).
- Parity sectors at normal incidence: the centred pillar is even under x -> -x and y -> -y, so an x-polarised
  source excites only `e_x` even-even, `e_y` odd-odd, `h_x` odd-odd, `h_y` even-even (in `(m, n)`). Each
  component is expanded on orthonormal mirror-symmetric combinations of the orders `(+-m, +-n)`, labelled by a
  representative `m, n >= 0`. In that basis `Kx`, `Ky` are diagonal maps between classes (`Kx u_odd(m) = kx(m)
  u_even(m)`), the rectangle's matrices are products of 1-D class-projected Toeplitz matrices, and the sector
  needs only three N/4-sized blocks: `eps_xx` even-even, `eps_yy` odd-odd, and `[[eps]]^-1` odd-even (one
  ~N/4 inverse). The eigenproblem is (N_ee + N_oo)^2 = 99 x 99 at 197 orders, not 394 x 394, and real
  (np.linalg.eig on float64, LAPACK dgeev).
- One layer between two half-spaces is solved for the incident wave alone (as metaii's `Settings::direct`):
  with Rumpf's `psi = [W W; -V V] [c+; c-]`, `c-` referred to the far side, continuity gives
  `[[Vr W + V, (Vr W - V) X], [(Vt W - V) X, Vt W + V]] [c+; c-] = [2 Vr s; 0]`, `X = exp(-LAM k0 h)`; the
  half-spaces' `V` are diagonal per order and applied elementwise.
- Powers per order from `(e_x, e_y, e_z = -(kx e_x + ky e_y) / kz)`, times `Re kz / kz_inc`.
- The empty cell (a uniform air layer) is analytic: Airy's formula, computed inside every solve (negligible).
- `--check` also solves the whole 2N space without the reduction (complex eig of the 2N x 2N matrix, the
  4N x 4N system) to validate the sector algebra.

**What is timed.** One solve = the Fourier coefficients, the 1-D Toeplitz matrices and their inverses, the
class blocks, the sector `P`, `Q`, `Omega^2`, the eigendecomposition, `V`, the 2r x 2r solve and the outputs
(T00, T, R, phase). Cached outside the timed solve, once per truncation: the order list and the integer index
arrays of the sector bases (geometry- and wavelength-independent bookkeeping). The phase's 2 pi branch (metaii
unwraps along widths from 0) is fixed once, untimed, by unwrapping 8 widths from 0 at 49 orders.

**Usage.** `target/py-venv/bin/python scripts/numpy_rcwa.py [--width 300nm] [--runs 10] [--json] [--check]`.
Runs on one BLAS thread (OMP/OPENBLAS/MKL_NUM_THREADS=1 are set here, before numpy is imported). It calls
`target/release/metaii` for the comparison at equal truncation, the converged reference (`metaii rcwa
--harmonics 2001`, and 1389 for its uncertainty) and metaii's own single-solve time (`metaii bench rcwa`).
`--check` only asserts numpy-vs-metaii agreement of t00 at 49 circular orders to 1e-9 (and the sector solve
against the whole-space one) and exits nonzero otherwise.
"""

import os

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_v] = "1"

import argparse  # noqa: E402
import json  # noqa: E402
import math  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from dataclasses import dataclass, replace  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
METAII = ROOT / "target" / "release" / "metaii"


@dataclass(frozen=True)
class Cell:
    """The paper's cell, SI units."""

    period: float = 416e-9
    height: float = 500e-9
    width: float = 300e-9
    n_pillar: float = 1.9
    n_background: float = 1.0
    n_substrate: float = 1.46
    n_exit: float = 1.0
    wavelength: float = 547e-9


# --- truncations and the sector bases (cached per truncation, untimed) ---------------------------------------


def circular_orders(n):
    """metaii's `rcwa::orders` on a square lattice: sorted by |G| (ties by (m, n)), whole shells only."""
    r = int(math.ceil(math.sqrt(n))) + 2
    m, k = (a.ravel() for a in np.meshgrid(np.arange(-r, r + 1), np.arange(-r, r + 1), indexing="ij"))
    g2 = (m * m + k * k).astype(float)
    idx = np.lexsort((k, m, g2))
    m, k, g2 = m[idx], k[idx], g2[idx]
    keep = min(n, len(m))
    while 1 < keep < len(m) and abs(g2[keep] - g2[keep - 1]) <= 1e-12 * g2[keep]:
        keep -= 1
    return m[:keep], k[:keep]


def square_orders(big_m):
    """|m|, |n| <= M: (2M + 1)^2 orders."""
    m, k = np.meshgrid(np.arange(-big_m, big_m + 1), np.arange(-big_m, big_m + 1), indexing="ij")
    return m.ravel(), k.ravel()


class Truncation:
    """The retained orders and the index arrays of the x-polarised sector's bases.

    Representatives `(m, n)`, `m, n >= 0`, of the mirror orbits; class EE (every representative: e_x and h_y),
    OO (m, n > 0: e_y and h_x) and OE (m > 0: the class `[[eps]]^-1` is needed in)."""

    def __init__(self, name, m, n):
        self.name, self.m, self.n = name, np.asarray(m), np.asarray(n)
        self.size = len(self.m)
        self.mx, self.my = int(np.abs(self.m).max()), int(np.abs(self.n).max())
        ee = (self.m >= 0) & (self.n >= 0)
        self.ee_m, self.ee_n = self.m[ee], self.n[ee]
        pos = {(a, b): i for i, (a, b) in enumerate(zip(self.ee_m.tolist(), self.ee_n.tolist()))}
        oo = (self.ee_m > 0) & (self.ee_n > 0)
        oe = self.ee_m > 0
        self.oo_in_ee = np.flatnonzero(oo)  # OO representatives' rows in EE
        self.oe_in_ee = np.flatnonzero(oe)
        self.oo_in_oe = np.flatnonzero(self.ee_n[oe] > 0)  # OO representatives' rows in OE
        self.zero = pos[(0, 0)]
        self.a, self.b, self.c = int(ee.sum()), int(oo.sum()), int(oe.sum())
        self.r = self.a + self.b  # the sector's size
        # Gather indices into the 1-D class matrices: even classes by m (0..M), odd ones by m - 1 (1..M).
        self.ee_mi, self.ee_ni = np.ix_(self.ee_m, self.ee_m), np.ix_(self.ee_n, self.ee_n)
        oo_m, oo_n = self.ee_m[oo], self.ee_n[oo]
        self.oo_mi, self.oo_ni = np.ix_(oo_m - 1, oo_m - 1), np.ix_(oo_n - 1, oo_n - 1)
        oe_m, oe_n = self.ee_m[oe], self.ee_n[oe]
        self.oe_mi, self.oe_ni = np.ix_(oe_m - 1, oe_m - 1), np.ix_(oe_n, oe_n)
        self.oo_m, self.oo_n, self.oe_m, self.oe_n = oo_m, oo_n, oe_m, oe_n
        self.ee_dm = np.equal.outer(self.ee_m, self.ee_m)
        self.oo_dn = np.equal.outer(oo_n, oo_n)
        self.ix_ee_oe = np.ix_(self.oe_in_ee, self.oe_in_ee)
        self.ix_oo_oo_in_oe = np.ix_(self.oo_in_oe, self.oo_in_oe)

    def label(self):
        return f"{self.name} {self.size}"


def circular(n):
    m, k = circular_orders(n)
    return Truncation("circular", m, k)


def square(big_m):
    m, k = square_orders(big_m)
    return Truncation("square", m, k)


# --- the 1-D pieces ------------------------------------------------------------------------------------------


def toeplitz(coef, big_m):
    """T[i, j] = coef[j - i] over -M..M, from coef(p) tabulated at p = -2M..2M."""
    i = np.arange(2 * big_m + 1)
    return coef[(i[None, :] - i[:, None]) + 2 * big_m]


def band(f, big_m):
    """Fourier coefficients f sinc(pi p f), p = -2M..2M, of a centred band of fractional width f."""
    p = np.arange(-2 * big_m, 2 * big_m + 1)
    return f * np.sinc(p * f)


def class_even(a, big_m):
    """The even class of a centrosymmetric (2M+1)^2 matrix on the orthonormal basis e_0, (e_m + e_-m)/sqrt 2."""
    k = np.arange(big_m + 1)
    s = a[np.ix_(k + big_m, k + big_m)] + a[np.ix_(k + big_m, big_m - k)]
    norm = np.where(k > 0, math.sqrt(2.0), 1.0)
    w = np.where(k > 0, 1.0, 0.5)
    return s * (norm[:, None] / norm[None, :]) * w[None, :]


def class_odd(a, big_m):
    """The odd class, basis (e_m - e_-m)/sqrt 2, m = 1..M."""
    k = np.arange(1, big_m + 1)
    return a[np.ix_(k + big_m, k + big_m)] - a[np.ix_(k + big_m, big_m - k)]


def zigzag_line_inverse(eb, ep, f, big_m):
    """`[[1/eps]]^-1` of one line through the pillar, over -M..M (Li's inverse rule)."""
    g = (1.0 / ep - 1.0 / eb) * band(f, big_m)
    g[2 * big_m] += 1.0 / eb
    return np.linalg.inv(toeplitz(g, big_m))


def fabry_perot(n1, n, n3, h, wavelength):
    """The empty cell: transmission of a slab between two half-spaces at normal incidence (exp(-i omega t))."""
    k = 2 * math.pi / wavelength
    t12, t23 = 2 * n1 / (n1 + n), 2 * n / (n + n3)
    r12, r23 = (n1 - n) / (n1 + n), (n - n3) / (n + n3)
    ph = np.exp(1j * k * n * h)
    return t12 * t23 * ph / (1 + r12 * r23 * ph * ph)


def forward_root(l2):
    """The forward branch of sqrt: Re > 0 (decaying), or Im > 0 when (numerically) propagating."""
    lam = np.sqrt(l2.astype(complex))
    tol = 1e-8 * np.abs(lam)
    flip = (lam.real < -tol) | ((np.abs(lam.real) <= tol) & (lam.imag < 0))
    return np.where(flip, -lam, lam)


def wavevectors(cell, m, n):
    """Normalised kx, ky of orders (m, n) at normal incidence, with metaii's Wood-anomaly nudge."""
    lam, period = cell.wavelength, cell.period
    kx, ky = -m * lam / period, -n * lam / period
    media = [1.0, cell.n_substrate**2, cell.n_exit**2]
    if any(np.any(np.abs((e - kx * kx - ky * ky) / e) < 1e-12) for e in media):
        kx, ky = kx * (1 + 1e-10), ky * (1 + 1e-10)
    return kx, ky


# --- the sector solve (the timed one) --------------------------------------------------------------------------


def solve(cell, tr):
    """One solve of the cell in the x-polarised parity sector. Returns t00 (exp(-i omega t)), T00, T, R, the
    wrapped phase against the empty cell."""
    lam = cell.wavelength
    k0h = 2 * math.pi / lam * cell.height
    eb, ep = cell.n_background**2, cell.n_pillar**2
    n1, n3 = cell.n_substrate, cell.n_exit
    f = cell.width / cell.period
    kx, ky = wavevectors(cell, tr.ee_m.astype(float), tr.ee_n.astype(float))  # per EE representative
    a, b, r = tr.a, tr.b, tr.r
    kx_oo, ky_oo, kx_oe = kx[tr.oo_in_ee], ky[tr.oo_in_ee], kx[tr.oe_in_ee]
    kxky_oo = kx_oo * ky_oo

    if f == 0.0 or ep == eb:
        # No pillar: a uniform layer, analytic modes (W = I, diagonal V), as metaii.
        w, q, lam_modes, omega2 = None, None, None, None
    else:
        # 1-D pieces: the bands' Toeplitz matrices and the lines' inverse rule (square lattice, square pillar:
        # x and y share them when the truncation's extents agree).
        mx, my = tr.mx, tr.my
        sx = toeplitz(band(f, mx), mx)
        sy = sx if my == mx else toeplitz(band(f, my), my)
        cx = zigzag_line_inverse(eb, ep, f, mx)
        cy = cx if my == mx else zigzag_line_inverse(eb, ep, f, my)
        sx_e, sx_o = class_even(sx, mx), class_odd(sx, mx)
        sy_e, sy_o = class_even(sy, my), class_odd(sy, my)
        cx_e, cy_o = class_even(cx, mx), class_odd(cy, my)
        # eps_xx (even-even): inverse rule along x per line, Laurent across the lines.
        sy_ee = sy_e[tr.ee_ni]
        exx = cx_e[tr.ee_mi] * sy_ee + eb * tr.ee_dm * (np.eye(a) - sy_ee)
        # eps_yy (odd-odd): inverse rule along y per column, Laurent across.
        sx_oo = sx_o[tr.oo_mi]
        eyy = sx_oo * cy_o[tr.oo_ni] + eb * tr.oo_dn * (np.eye(b) - sx_oo)
        # [[eps]]^-1 in the odd-even class (the only class P needs in this sector).
        lau = (ep - eb) * sx_o[tr.oe_mi] * sy_e[tr.oe_ni]
        lau[np.diag_indices_from(lau)] += eb
        z = np.linalg.inv(lau)
        # P: rows (e_x EE, e_y OO), columns (h_x OO, h_y EE).
        p = np.zeros((r, r))
        p[tr.oe_in_ee, :b] = kx_oe[:, None] * z[:, tr.oo_in_oe] * ky_oo[None, :]
        p[:a, b:] = np.eye(a)
        p[:a, b:][tr.ix_ee_oe] -= kx_oe[:, None] * z * kx_oe[None, :]
        p[a:, :b] = ky_oo[:, None] * z[tr.ix_oo_oo_in_oe] * ky_oo[None, :] - np.eye(b)
        p[a:, b + tr.oe_in_ee] = -ky_oo[:, None] * z[tr.oo_in_oe, :] * kx_oe[None, :]
        # Q: rows (h_x OO, h_y EE), columns (e_x EE, e_y OO).
        q = np.zeros((r, r))
        q[np.arange(b), tr.oo_in_ee] = kxky_oo
        q[:b, a:] = eyy - np.diag(kx_oo * kx_oo)
        q[b:, :a] = np.diag(ky * ky) - exx
        q[b + tr.oo_in_ee, a + np.arange(b)] = -kxky_oo
        omega2 = p @ q
        s2, w = np.linalg.eig(omega2)
        lam_modes = forward_root(s2)

    def kz(eps):
        return np.conj(np.sqrt(eps - kx * kx - ky * ky + 0j))

    def apply_uniform_v(eps, e, kzs):
        """`V e` of a uniform medium (`V = Q LAM^-1`, diagonal per order) for E-space rows `e` (r x k)."""
        lu = 1j * kzs
        ex, ey = e[:a], e[a:]
        out = np.empty((r,) + e.shape[1:], dtype=complex)
        lo = lu[tr.oo_in_ee]
        out[:b] = (kxky_oo / lo)[:, None] * ex[tr.oo_in_ee] + ((eps - kx_oo**2) / lo)[:, None] * ey
        out[b:] = ((ky * ky - eps) / lu)[:, None] * ex
        out[b + tr.oo_in_ee] -= (kxky_oo / lo)[:, None] * ey
        return out

    kz_ref, kz_trn = kz(n1 * n1), kz(n3 * n3)
    if w is None:
        kz_l = kz(eb)
        lam_modes = np.concatenate([1j * kz_l, 1j * kz_l[tr.oo_in_ee]])
        w = np.eye(r)
        v = apply_uniform_v(eb, w, kz_l)
    else:
        v = (q @ w.real + 1j * (q @ w.imag)) / lam_modes[None, :]
    x = np.exp(-lam_modes * k0h)
    vr_w, vt_w = apply_uniform_v(n1 * n1, w, kz_ref), apply_uniform_v(n3 * n3, w, kz_trn)
    big = np.empty((2 * r, 2 * r), dtype=complex)
    big[:r, :r] = vr_w + v
    big[:r, r:] = (vr_w - v) * x[None, :]
    big[r:, :r] = (vt_w - v) * x[None, :]
    big[r:, r:] = vt_w + v
    src = np.zeros((r, 1), dtype=complex)
    src[tr.zero] = 1.0  # x-polarised, unit amplitude (its conjugate, for Rumpf's convention, is the same)
    rhs = np.zeros((2 * r, 1), dtype=complex)
    rhs[:r] = 2 * apply_uniform_v(n1 * n1, src, kz_ref)
    c = np.linalg.solve(big, rhs)[:, 0]
    cp, cm = c[:r], c[r:]
    refl = w @ (cp + x * cm) - src[:, 0]
    trans = w @ (x * cp + cm)

    def power(e, kzs):
        ex = e[:a]
        ey = np.zeros(a, dtype=complex)
        ey[tr.oo_in_ee] = e[a:]
        ez2 = np.abs(kx * ex + ky * ey) ** 2 / np.abs(kzs) ** 2
        return np.sum(kzs.real / n1 * (np.abs(ex) ** 2 + np.abs(ey) ** 2 + ez2))

    t00 = np.conj(trans[tr.zero])
    t00_power = kz_trn[tr.zero].real / n1 * abs(t00) ** 2
    t_empty = fabry_perot(n1, cell.n_background, n3, cell.height, lam)
    return {
        "t00": complex(t00),
        "t00_power": float(t00_power),
        "t_total": float(power(trans, kz_trn)),
        "r_total": float(power(refl, kz_ref)),
        "phase_wrapped": float(np.angle(t00 / t_empty)),
        "sector_size": r,
        "omega2": omega2,
    }


# --- the whole 2N space, for --check ------------------------------------------------------------------------


def solve_full(cell, tr):
    """The same cell without the parity reduction (2N x 2N eigenproblem, complex, and the 4N x 4N system)."""
    lam = cell.wavelength
    k0h = 2 * math.pi / lam * cell.height
    eb, ep = cell.n_background**2, cell.n_pillar**2
    n1, n3 = cell.n_substrate, cell.n_exit
    f = cell.width / cell.period
    m, n = tr.m, tr.n
    nn = tr.size
    kx, ky = wavevectors(cell, m.astype(float), n.astype(float))
    dm, dn = m[None, :] - m[:, None], n[None, :] - n[:, None]
    mx, my = tr.mx, tr.my
    sxp, syp = band(f, mx), band(f, my)
    sx, sy = sxp[dm + 2 * mx], syp[dn + 2 * my]
    eye = np.eye(nn)
    laurent = eb * eye + (ep - eb) * sx * sy
    cx, cy = zigzag_line_inverse(eb, ep, f, mx), zigzag_line_inverse(eb, ep, f, my)
    exx = cx[np.ix_(m + mx, m + mx)] * sy + eb * (dm == 0) * ((dn == 0) - sy)
    eyy = cy[np.ix_(n + my, n + my)] * sx + eb * (dn == 0) * ((dm == 0) - sx)
    z = np.linalg.inv(laurent)
    kxd, kyd = np.diag(kx), np.diag(ky)
    p = np.block([[kxd @ z @ kyd, eye - kxd @ z @ kxd], [kyd @ z @ kyd - eye, -kyd @ z @ kxd]])
    q = np.block([[kxd @ kyd, eyy - kxd @ kxd], [kyd @ kyd - exx, -kxd @ kyd]])
    s2, w = np.linalg.eig((p @ q).astype(complex))
    lm = forward_root(s2)
    v = q @ w / lm[None, :]

    def kz(eps):
        return np.conj(np.sqrt(eps - kx * kx - ky * ky + 0j))

    def v_uniform(eps):
        lu = 1j * kz(eps)
        return np.block([[np.diag(kx * ky / lu), np.diag((eps - kx * kx) / lu)], [np.diag((ky * ky - eps) / lu), np.diag(-kx * ky / lu)]])

    vr, vt = v_uniform(n1 * n1), v_uniform(n3 * n3)
    x = np.exp(-lm * k0h)
    big = np.block([[vr @ w + v, (vr @ w - v) * x], [(vt @ w - v) * x, vt @ w + v]])
    i0 = int(np.flatnonzero((m == 0) & (n == 0))[0])
    src = np.zeros(2 * nn, dtype=complex)
    src[i0] = 1.0
    c = np.linalg.solve(big, np.concatenate([2 * vr @ src, np.zeros(2 * nn)]))
    cp, cm = c[: 2 * nn], c[2 * nn :]
    refl = w @ (cp + x * cm) - src
    trans = w @ (x * cp + cm)

    def power(e, kzs):
        ex, ey = e[:nn], e[nn:]
        ez = -(kx * ex + ky * ey) / kzs
        return float(np.sum(kzs.real / n1 * (np.abs(ex) ** 2 + np.abs(ey) ** 2 + np.abs(ez) ** 2)))

    kz_ref, kz_trn = kz(n1 * n1), kz(n3 * n3)
    t00 = np.conj(trans[i0])
    return {"t00": complex(t00), "t00_power": float(kz_trn[i0].real / n1 * abs(t00) ** 2), "t_total": power(trans, kz_trn), "r_total": power(refl, kz_ref)}


# --- metaii ---------------------------------------------------------------------------------------------------


def metaii(*args):
    out = subprocess.run([str(METAII), *args, "--json"], check=True, capture_output=True, text=True)
    return json.loads(out.stdout)


def metaii_rcwa(width_nm, harmonics):
    return metaii("rcwa", "--width", f"{width_nm}nm", "--harmonics", str(harmonics), "--max-time", "none")


def wrap(x):
    return (x + math.pi) % (2 * math.pi) - math.pi


def branch(wrapped, anchor):
    """The 2 pi branch of `wrapped` nearest `anchor`."""
    return wrapped + 2 * math.pi * round((anchor - wrapped) / (2 * math.pi))


def unwrapped_anchor(cell, steps=8):
    """The phase unwrapped along widths from 0 (as metaii does), at 49 circular orders: fixes the branch."""
    tr = circular(49)
    phase = 0.0
    for i in range(1, steps + 1):
        s = solve(replace(cell, width=cell.width * i / steps), tr)
        phase += wrap(s["phase_wrapped"] - phase)
    return phase


def eig_time(matrix, runs):
    """The median time of np.linalg.eig of one matrix: the part of a solve no bookkeeping can remove."""
    times = []
    for _ in range(max(runs, 1)):
        t0 = time.perf_counter()
        np.linalg.eig(matrix)
        times.append(time.perf_counter() - t0)
    return float(np.median(times))


def time_solve(cell, tr, runs):
    times = []
    for _ in range(runs):
        t0 = time.perf_counter()
        out = solve(cell, tr)
        times.append(time.perf_counter() - t0)
    return float(np.median(times)), out


def parse_nm(s):
    s = s.strip().lower()
    return float(s[:-2]) if s.endswith("nm") else float(s) * 1e9


def environment():
    cpu = "unknown"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    try:
        blas = np.show_config(mode="dicts")["Build Dependencies"]["blas"]
        blas = f"{blas.get('name')} {blas.get('version')}"
    except Exception:  # noqa: BLE001 (only a label)
        blas = "unknown"
    threads = {v: os.environ.get(v) for v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")}
    return {
        "cpu": cpu,
        "numpy": np.__version__,
        "blas": blas,
        "blas_threads": "1 (OMP_NUM_THREADS=OPENBLAS_NUM_THREADS=MKL_NUM_THREADS=1 set before importing numpy)",
        "thread_env": threads,
        "load_average": os.getloadavg()[0],
    }


def check(cell, width_nm):
    """numpy vs metaii at 49 circular orders (t00 to 1e-9), and the sector vs the whole space."""
    tr = circular(49)
    sec, full = solve(cell, tr), solve_full(cell, tr)
    ref = metaii_rcwa(width_nm, 49)
    d_metaii = abs(sec["t00"] - complex(ref["t00_re"], ref["t00_im"]))
    d_full = abs(sec["t00"] - full["t00"])
    energy = abs(sec["t_total"] + sec["r_total"] - 1)
    ok = d_metaii < 1e-9 and d_full < 1e-10 and energy < 1e-9
    print(f"check, 49 circular orders ({tr.size}), width {width_nm:g} nm:")
    print(f"  |t00 numpy - t00 metaii| = {d_metaii:.2e} (need < 1e-9)")
    print(f"  |t00 sector - t00 whole space| = {d_full:.2e} (need < 1e-10); R + T - 1 = {sec['t_total'] + sec['r_total'] - 1:.1e}")
    print("  OK" if ok else "  FAILED")
    return ok


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--width", default="300nm", help="pillar side (default 300nm)")
    ap.add_argument("--runs", type=int, default=10, help="timed runs per truncation (median reported)")
    ap.add_argument("--json", action="store_true", help="one JSON object on stdout")
    ap.add_argument("--check", action="store_true", help="assert numpy = metaii at 49 orders to 1e-9 and exit")
    ap.add_argument("--reference-harmonics", type=int, default=2001, help="metaii's converged value (default 2001)")
    ap.add_argument("--spread-harmonics", type=int, default=1389, help="second metaii truncation, for the reference's uncertainty")
    args = ap.parse_args()
    width_nm = parse_nm(args.width)
    cell = Cell(width=width_nm * 1e-9)
    if args.check:
        sys.exit(0 if check(cell, width_nm) else 1)

    t_start = time.perf_counter()
    env = environment()
    say = (lambda *a: None) if args.json else print
    say(f"CPU: {env['cpu']}; numpy {env['numpy']} ({env['blas']}); BLAS threads: {env['blas_threads']}; load average {env['load_average']:.2f}")
    say(f"cell: square pillar {width_nm:g} nm, n 1.9, 500 nm tall, period 416 nm, glass 1.46 -> air, 547 nm, x-polarised, normal incidence")

    # The converged value, from metaii at high orders.
    ref = metaii_rcwa(width_nm, args.reference_harmonics)
    spread = metaii_rcwa(width_nm, args.spread_harmonics)
    ref_phase, ref_t00p = ref["phase_rad"], ref["t00_power"]
    unc_phase, unc_t00p = abs(ref_phase - spread["phase_rad"]), abs(ref_t00p - spread["t00_power"])
    say(
        f"converged reference: metaii rcwa --harmonics {args.reference_harmonics} ({ref['orders']} orders, Li): phase {ref_phase:.6f} rad, T00 {ref_t00p:.6f}"
        f" (uncertainty taken as the change from {spread['orders']} orders: {unc_phase:.1e} rad, {unc_t00p:.1e})"
    )
    anchor = unwrapped_anchor(cell)

    # metaii at 197 orders and its single-solve time.
    m197 = metaii_rcwa(width_nm, 197)
    m197_t00 = complex(m197["t00_re"], m197["t00_im"])
    bench = metaii("bench", "rcwa", "--harmonics", "197", "--runs", str(max(args.runs, 1)))
    case = next(c for c in bench["cases"] if c["shape"] == "square")
    metaii_s = case["solve_median_s"]
    m197_phase_err = m197["phase_rad"] - ref_phase

    # numpy: circular 197, then square truncations; more squares if none of 225/289/441 reaches metaii's accuracy.
    rows = []

    omegas = {}

    def run(tr):
        sec, out = time_solve(cell, tr, args.runs)
        omegas[tr.label()] = out["omega2"]
        phase = branch(out["phase_wrapped"], anchor)
        row = {
            "truncation": tr.name,
            "orders": tr.size,
            "sector_size": out["sector_size"],
            "median_s": sec,
            "t00_re": out["t00"].real,
            "t00_im": out["t00"].imag,
            "t00_power": out["t00_power"],
            "t_total": out["t_total"],
            "r_total": out["r_total"],
            "phase_rad": phase,
            "phase_error_rad": phase - ref_phase,
            "t00_power_error": out["t00_power"] - ref_t00p,
        }
        rows.append(row)
        say(
            f"  {tr.label():>13}  sector {row['sector_size']:4d}  {sec * 1e3:8.2f} ms  t00 {row['t00_re']:+.12f}{row['t00_im']:+.12f}i"
            f"  T00 {row['t00_power']:.6f}  T {row['t_total']:.6f}  R {row['r_total']:.6f}  phase {phase:.6f}"
            f"  err phase {row['phase_error_rad']:+.1e}  T00 {row['t00_power_error']:+.1e}"
        )
        return row

    say(f"numpy, one solve (median of {args.runs}), errors against the reference:")
    say("  (timed: coefficients, 1-D inverses, class blocks, sector P/Q, eig, V, the 2r x 2r solve, outputs; cached per truncation:"
        " order list and sector index arrays; empty cell analytic, inside the solve)")
    c197 = run(circular(197))
    c197_omega2 = omegas[circular(197).label()]
    squares = [run(square(big_m)) for big_m in (7, 8, 10)]
    target = abs(m197_phase_err)
    equal = next((r for r in squares if abs(r["phase_error_rad"]) <= target), None)
    big_m = 10
    while equal is None and big_m < 30:
        big_m += 1
        r = run(square(big_m))
        squares.append(r)
        equal = r if abs(r["phase_error_rad"]) <= target else None

    np_t00 = complex(c197["t00_re"], c197["t00_im"])
    agreement = abs(np_t00 - m197_t00)
    say(
        f"metaii rcwa --harmonics 197: t00 {m197_t00.real:+.12f}{m197_t00.imag:+.12f}i, T00 {m197['t00_power']:.6f}, phase {m197['phase_rad']:.6f}"
        f" (error {m197_phase_err:+.1e} rad, T00 {m197['t00_power'] - ref_t00p:+.1e})"
    )
    say(f"|t00 numpy - t00 metaii| at 197 circular orders: {agreement:.2e}; phase difference {c197['phase_rad'] - m197['phase_rad']:+.1e} rad")
    say(f"metaii bench rcwa --harmonics 197 (square {case['width_m'] * 1e9:.0f} nm, 1 thread): solve_median_s {metaii_s * 1e3:.2f} ms")
    if abs(case["width_m"] * 1e9 - width_nm) > 1e-6:
        say(f"  (note: metaii's bench times its 300 nm pillar, not the {width_nm:g} nm asked for here)")
    eig_s = eig_time(c197_omega2, args.runs)
    say(f"np.linalg.eig of the 197-order sector matrix ({c197_omega2.shape[0]} x {c197_omega2.shape[1]}) alone: {eig_s * 1e3:.2f} ms"
        f" (median of {args.runs}), {eig_s / c197['median_s']:.0%} of numpy's solve; {eig_s / metaii_s:.0%} of metaii's")
    ratio_197 = c197["median_s"] / metaii_s
    say(f"ratio numpy / metaii at 197 circular orders: {ratio_197:.1f}x")
    ratio_equal = equal["median_s"] / metaii_s if equal else None
    if equal:
        say(
            f"equal accuracy: the smallest square truncation with |phase error| <= metaii's at 197 ({target:.1e} rad) is {equal['orders']} orders"
            f" (|error| {abs(equal['phase_error_rad']):.1e} rad, {equal['median_s'] * 1e3:.1f} ms): ratio {ratio_equal:.1f}x"
        )
    else:
        say(f"equal accuracy: no square truncation up to {squares[-1]['orders']} orders reaches metaii's phase error at 197 ({target:.1e} rad)")
    total = time.perf_counter() - t_start
    say(f"script wall time {total:.1f} s")

    if args.json:
        out = {
            "environment": env,
            "cell": {**cell.__dict__, "shape": "square"},
            "timed_solve": "coefficients, 1-D inverses, class blocks, sector P/Q, eig, V, direct 2r x 2r solve, T00/T/R/phase; cached per truncation: order list and sector index arrays; empty cell analytic (Airy) inside the solve",
            "reference": {
                "source": f"metaii rcwa --width {width_nm:g}nm --harmonics {args.reference_harmonics}",
                "orders": ref["orders"],
                "phase_rad": ref_phase,
                "t00_power": ref_t00p,
                "phase_uncertainty_rad": unc_phase,
                "t00_power_uncertainty": unc_t00p,
                "uncertainty_from_orders": spread["orders"],
            },
            "numpy": rows,
            "metaii_197": {
                "t00_re": m197_t00.real,
                "t00_im": m197_t00.imag,
                "t00_power": m197["t00_power"],
                "t_total": m197["t_total"],
                "r_total": m197["r_total"],
                "phase_rad": m197["phase_rad"],
                "phase_error_rad": m197_phase_err,
                "t00_power_error": m197["t00_power"] - ref_t00p,
                "t00_difference_from_numpy": agreement,
                "solve_median_s": metaii_s,
                "bench_threads": bench.get("threads"),
            },
            "ratio_197_circular": ratio_197,
            "numpy_eig_197_s": eig_s,
            "equal_accuracy": None
            if equal is None
            else {"numpy_orders": equal["orders"], "numpy_truncation": "square", "numpy_median_s": equal["median_s"], "ratio": ratio_equal},
            "script_seconds": total,
        }
        print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
