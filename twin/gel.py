"""Contact mechanics of the sensor's gel: an elastic layer on a rigid backing, pressed through unilateral contact.

Pure code (numpy/scipy, one compiled loop): from a rigid interference map to the contact pressure, the gel
surface's displacement and the normal force. Units: mm, MPa (= N/mm²), N.

**The layer.** A linear elastic layer of thickness t (Young's modulus E, Poisson's ratio ν) bonded
to a rigid backing, its free surface loaded by a normal pressure p without shear (a frictionless
contact). In Fourier space (wave number k) the surface's normal displacement is

    ŵ(k) = (2 / E*) · Φ(k·t) / k · p̂(k),   E* = E / (1 − ν²),
    Φ(s) = [(3 − 4ν) sinh 2s − 2s] / [(3 − 4ν) cosh 2s + 2s² + (1 − 2ν)² + 4(1 − ν)²]

(the bonded-base layer of the classical layered-solid literature, e.g. K. L. Johnson, *Contact
Mechanics*, §5.9, and the layered-half-space kernels used by FFT contact solvers). Its limits are
checked by the tests: Φ → 1 for k·t → ∞ (the Boussinesq half-space, w = (1 − ν²)·P / (π·E·r) for
a point load), ŵ/p̂ → t·(1 + ν)(1 − 2ν) / (E·(1 − ν)) for k·t → 0 (a thin layer is a Winkler
foundation with the constrained modulus), and for ν = ½ the thin-layer limit t³k²/E of a squeezed
incompressible film. On a grid of cells hx × hy the influence coefficient of a cell's uniform
pressure on a cell centre is Love's exact half-space integral of 1/r over the cell plus the layer's
smooth correction (1 − ν²)/(π·E·t) · C(r/t) · hx·hy with C(ρ) = ∫₀^∞ (Φ(s) − 1) J₀(sρ) ds, which
cancels the half-space's long-range tail: the layer's response decays within a few t.

**Unilateral contact.** With g the rigid interference (how far the indenter's surface lies beyond
the undeformed gel surface; ≤ 0 where it does not reach it) the pressure solves

    w = K ∗ p,   p ≥ 0,   w ≥ g,   p · (w − g) = 0,

i.e. the gel surface follows the indenter exactly where it is pressed and sags (never through the
indenter) elsewhere. It is solved for a prescribed approach (the sensor pose is given) with
Polonsky & Keer's conjugate-gradient method (Wear 231, 1999). Only the cells with g > 0 can carry
pressure, and the iteration reads the displacement only there, so it runs on them alone: for a
contact of few cells (a Braille press touches only the dot caps: ≈ 250–400 of the 50 × 88 cells)
with their influence matrix, compiled (``twin._kernels.contact_cg``); for a broad one with
convolutions by FFT on a zero-padded grid (Liu, Wang & Liu's DC-FFT, Wear 243, 2000) over the
bounding box of the indenter's footprint. Both are the same iteration (tested to agree to 1e-6 mm);
the surface displacement is then K ∗ p everywhere, by FFT.

**Finite strain.** A linear layer gives F ∝ d for a flat punch; the real gel stiffens (F ∝ d^1.1–1.2,
most for the largest punches). The model adds the second-order term of the gel column's
compression where it is in contact, p = p_lin + ζ·E·(w/t)² (a neo-Hookean column in uniaxial
compression has ζ = 1; ζ is fitted), evaluated on the linear solution, which keeps its
displacement field (perturbation to second order). Force F = Σ p · hx·hy.

What is fitted and how well is in ``docs/twin.md`` ("Gel mechanics") and ``braille-calibrate``'s
report; the optics that turn the displacement into an image stay phenomenological (twin/sensor.py).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
import scipy.fft as sfft
from scipy import special

from twin import _kernels

RHO_MAX = 25.0  # the correction table reaches r = 25·t (beyond any grid the twin uses)


def layer_phi(s: np.ndarray, nu: float) -> np.ndarray:
    """Φ(s), the bonded layer's compliance relative to the half-space's, at s = k·t (dimensionless)."""
    s = np.asarray(s, np.float64)
    out = np.ones_like(s)
    m = s < 20.0  # beyond, Φ = 1 to double precision (and cosh would overflow far out)
    x = s[m]
    k = 3.0 - 4.0 * nu
    out[m] = (k * np.sinh(2 * x) - 2 * x) / (k * np.cosh(2 * x) + 2 * x * x + (1 - 2 * nu) ** 2 + 4 * (1 - nu) ** 2)
    return out


@lru_cache(maxsize=8)
def correction_table(nu: float, n: int = 1251) -> tuple[np.ndarray, np.ndarray]:
    """``(ρ, C(ρ))`` with C(ρ) = ∫₀^∞ (Φ(s) − 1) J₀(sρ) ds on ρ ∈ [0, RHO_MAX] (trapezoid rule in s)."""
    s = np.linspace(0.0, 20.0, 8001)  # Φ − 1 ~ s²·e^(−2s): below 1e-15 at s = 20; ds resolves J₀ up to ρ = 25
    f = layer_phi(s, nu) - 1.0
    rho = np.linspace(0.0, RHO_MAX, n)
    C = np.empty(n)
    for i in range(0, n, 125):
        r = rho[i:i + 125]
        C[i:i + 125] = np.trapezoid(f[None, :] * special.j0(np.outer(r, s)), s, axis=1)
    return rho, C


def rect_inverse_r(x: np.ndarray, y: np.ndarray, a: float, b: float) -> np.ndarray:
    """∫∫ over |ξ| ≤ a, |η| ≤ b of 1 / √((x − ξ)² + (y − η)²) (Love's rectangle, mm)."""

    def G(u, v):  # ∂²G/∂u∂v = 1/√(u² + v²)
        au, av = np.abs(u), np.abs(v)
        with np.errstate(divide="ignore", invalid="ignore"):
            g1 = np.where(au > 0, u * np.arcsinh(v / np.where(au > 0, au, 1.0)), 0.0)
            g2 = np.where(av > 0, v * np.arcsinh(u / np.where(av > 0, av, 1.0)), 0.0)
        return g1 + g2

    return G(x + a, y + b) - G(x + a, y - b) - G(x - a, y + b) + G(x - a, y - b)


@dataclass(frozen=True)
class ContactSolution:
    """One solved contact on the layer's grid (arrays ``(ny, nx)``).

    Attributes:
        pressure_mpa: contact pressure, finite-strain term included (MPa); > 0 only in contact.
        displacement_mm: the gel surface's displacement w (mm), ≥ the interference everywhere (None where
            it was not asked for: :meth:`GelLayer.solve`).
        force_n: Σ pressure × cell area (N).
        iterations: conjugate-gradient iterations used.
        residual_mm: largest |w − g| over the contact (how well the gel follows the indenter).
    """

    pressure_mpa: np.ndarray
    displacement_mm: np.ndarray | None
    force_n: float
    iterations: int
    residual_mm: float


class GelLayer:
    """The layer's influence on a grid of ``(ny, nx)`` cells of ``hy × hx`` mm, and its contact solver.

    Args:
        modulus_mpa: E. poisson: ν. thickness_mm: t. stiffening: ζ of the finite-strain term.
        shape: ``(ny, nx)``. cell_mm: ``(hy, hx)``.
        tol: convergence of the conjugate gradient (relative change of the pressure, summed).
        max_iter: iteration cap (the solution of the last iteration is returned, its residual reported).
    """

    DENSE_MAX = 1000  # up to this many cells in reach, the solve iterates on them with their influence matrix

    def __init__(self, modulus_mpa: float, poisson: float, thickness_mm: float, stiffening: float,
                 shape: tuple[int, int], cell_mm: tuple[float, float], tol: float = 1e-4, max_iter: int = 100,
                 dense_max: int | None = None):
        if not (modulus_mpa > 0 and 0 <= poisson < 0.5 and thickness_mm > 0 and stiffening >= 0):
            raise ValueError(f"gel: need E > 0, 0 <= nu < 0.5, t > 0, zeta >= 0; got {modulus_mpa}, {poisson}, "
                             f"{thickness_mm}, {stiffening}")
        self.E, self.nu, self.t, self.zeta = float(modulus_mpa), float(poisson), float(thickness_mm), float(stiffening)
        self.ny, self.nx = (int(v) for v in shape)
        self.hy, self.hx = (float(v) for v in cell_mm)
        self.tol, self.max_iter = float(tol), int(max_iter)
        self.dense_max = self.DENSE_MAX if dense_max is None else int(dense_max)
        self._table = self._offset_table(self.ny, self.nx)  # K for every offset, (2ny − 1, 2nx − 1), mm/MPa
        self._full_hat = self._spectrum(self.ny, self.nx)
        self._box_spectra: dict[tuple[int, int], np.ndarray] = {}  # boxes are quantised: few shapes

    # -- influence coefficients -------------------------------------------------------------------
    def _offset_table(self, ny: int, nx: int) -> np.ndarray:
        """Influence (mm per MPa) of a cell's pressure on the cell ``(di, dj)`` away, |di| < ny, |dj| < nx."""
        di = np.arange(-(ny - 1), ny) * self.hy
        dj = np.arange(-(nx - 1), nx) * self.hx
        Y, X = np.meshgrid(di, dj, indexing="ij")
        c = (1 - self.nu ** 2) / (math.pi * self.E)
        half_space = c * rect_inverse_r(X, Y, self.hx / 2, self.hy / 2)
        rho, C = correction_table(round(self.nu, 6))
        r = np.hypot(X, Y) / self.t
        if r.max() > RHO_MAX:
            raise ValueError(f"gel: grid {ny} × {nx} of {self.hy} × {self.hx} mm spans more than {RHO_MAX}·t")
        layer = c / self.t * np.interp(r, rho, C) * self.hx * self.hy
        return half_space + layer

    def _wrapped(self, ph: int, pw: int) -> np.ndarray:
        """The kernel in FFT order on a ``(ph, pw)`` zero-padded grid (linear convolution of ≤ ph/2 × pw/2)."""
        ny, nx = self.ny, self.nx
        i = np.arange(ph)
        j = np.arange(pw)
        di = np.where(i < ph // 2, i, i - ph)
        dj = np.where(j < pw // 2, j, j - pw)
        di = np.clip(di, -(ny - 1), ny - 1)
        dj = np.clip(dj, -(nx - 1), nx - 1)
        return self._table[(di + ny - 1)[:, None], (dj + nx - 1)[None, :]]

    def _spectrum(self, bh: int, bw: int) -> np.ndarray:
        return sfft.rfft2(self._wrapped(2 * bh, 2 * bw).astype(np.float32), workers=1)

    def _box_spectrum(self, bh: int, bw: int) -> np.ndarray:
        key = (bh, bw)
        if key not in self._box_spectra:
            self._box_spectra[key] = self._spectrum(bh, bw)
        return self._box_spectra[key]

    def convolve(self, p: np.ndarray, spectrum: np.ndarray | None = None) -> np.ndarray:
        """``K ∗ p`` (mm) for a pressure map (MPa) no larger than the grid (default: the full grid)."""
        bh, bw = p.shape
        spec = self._full_hat if spectrum is None else spectrum
        ph, pw = 2 * bh, 2 * bw
        out = sfft.irfft2(sfft.rfft2(p.astype(np.float32), s=(ph, pw), workers=1) * spec, s=(ph, pw), workers=1)
        return out[:bh, :bw]

    # -- contact ------------------------------------------------------------------------------------
    def solve(self, g: np.ndarray, displacement: bool = True) -> ContactSolution:
        """The contact of an interference map ``g`` (mm, ``(ny, nx)``; ≤ 0 where the indenter does not reach).

        ``displacement=False`` leaves the surface's displacement out (``displacement_mm`` None,
        ``residual_mm`` NaN): the pressure and the force are the same, without the layer's last
        convolution (what the arm's compliance asks for).

        Raises:
            ValueError: for a map of another shape or with non-finite values.
        """
        p, it = self.pressure(g)
        return self.finish(g, p, it, displacement)

    def pressure(self, g: np.ndarray) -> tuple[np.ndarray, int]:
        """The linear (small-strain) contact pressure of ``g`` (MPa) and the iterations it took (:meth:`solve`)."""
        g = np.asarray(g, np.float64)
        if g.shape != (self.ny, self.nx):
            raise ValueError(f"gel: interference of shape {g.shape}, the layer's grid is {(self.ny, self.nx)}")
        if not np.all(np.isfinite(g)):
            raise ValueError("gel: the interference map holds NaN or infinite values")
        mask = g > 0
        p = np.zeros_like(g)
        if not mask.any():
            return p, 0
        cells = np.flatnonzero(mask)
        if len(cells) <= self.dense_max:  # few cells may touch (Braille caps): iterate on them alone
            rows, cols = np.divmod(cells, self.nx)
            A = np.empty((len(cells), len(cells)))
            _kernels.influence_matrix(self._table, rows, cols, self.ny, self.nx, A)
            gc = g.ravel()[cells]
            pc = np.empty_like(gc)
            it = _kernels.contact_cg(A, gc, gc * (self.E / self.t), self.tol, self.max_iter, pc)
            p.ravel()[cells] = pc
            return p, it
        rows, cols = np.flatnonzero(mask.any(1)), np.flatnonzero(mask.any(0))
        r0, r1, c0, c1 = rows[0], rows[-1] + 1, cols[0], cols[-1] + 1
        # quantise the box (few distinct FFT shapes: their spectra are cached), keep it inside the grid
        bh, bw = min(-(-(r1 - r0) // 8) * 8, self.ny), min(-(-(c1 - c0) // 8) * 8, self.nx)
        r0, c0 = min(r0, self.ny - bh), min(c0, self.nx - bw)
        box = (slice(r0, r0 + bh), slice(c0, c0 + bw))
        pb, it = self._cg(g[box], mask[box], self._box_spectrum(bh, bw))
        p[box] = pb
        return p, it

    def finish(self, g: np.ndarray, p: np.ndarray, it: int, displacement: bool = True) -> ContactSolution:
        """The solution of a linear pressure ``p`` of :meth:`pressure` (left as it is): finite strain, force, w.

        The surface's displacement everywhere (``displacement``: else None) is the layer's response to
        ``p``; the pressure then gains the second-order (finite-strain) term where the gel is in contact.
        """
        g = np.asarray(g, np.float64)
        inside = p > 0
        w, resid = None, float("nan")
        if displacement:
            w = self.convolve(p).astype(np.float64) if p.any() else np.zeros_like(g)  # nothing pressed: w = 0
            resid = float(np.abs(w[inside] - g[inside]).max()) if inside.any() else 0.0
        p = p.copy()
        if self.zeta > 0:
            p[inside] += self.zeta * self.E * (g[inside] / self.t) ** 2
        force = float(p.sum() * self.hx * self.hy)
        return ContactSolution(p, w, force, it, resid)

    def _cg(self, g: np.ndarray, cand: np.ndarray, spec: np.ndarray) -> tuple[np.ndarray, int]:
        """Polonsky & Keer's conjugate gradient for a prescribed approach (no load constraint)."""
        p = np.where(cand, g * (self.E / self.t), 0.0)  # start: a Winkler layer's pressure
        t_dir = np.zeros_like(g)
        G_old, delta = 1.0, 0.0
        it = 0
        for it in range(1, self.max_iter + 1):  # noqa: B007 - the count is returned
            w = self.convolve(p, spec)
            gap = w - g  # ≥ 0 wanted; = 0 where p > 0
            S = p > 0
            if not S.any():  # everything lost contact: restart from the interference
                p = np.where(cand, g * (self.E / self.t), 0.0)
                continue
            gs = gap[S]
            G = float(gs @ gs)
            t_dir = np.where(S, gap + (delta * G / G_old) * t_dir, 0.0)
            G_old = G
            r = self.convolve(t_dir, spec)
            den = float((r[S] * t_dir[S]).sum())
            tau = float((gs * t_dir[S]).sum()) / den if den != 0 else 0.0
            p_old = p
            p = p - tau * t_dir
            p[p < 0] = 0.0
            over = (~S) & cand & (gap < 0)  # the gel passes through the indenter here: bring it into contact
            delta = 0.0 if over.any() else 1.0
            p[over] -= tau * gap[over]
            total = p.sum()
            if total <= 0:
                continue
            if np.abs(p - p_old).sum() / total < self.tol:
                break
        return p, it
