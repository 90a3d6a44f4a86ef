"""Smoothing kernels with support radius 2h (2D and 3D).

The jitted functions work with the dimensionless shape ``f(q)``, ``q = r/h``; the kernel is
``W(r) = alpha_d f(q)`` and its gradient ``grad_i W_ij = x_ij * alpha_d g(q) / h**2`` with
``g(q) = f'(q)/q`` (finite at q = 0 for both kernels, so no division by r is needed).

- Wendland C2: ``f = (1 - q/2)**4 (2q + 1)``, ``alpha_2 = 7/(4 pi h^2)``,
  ``alpha_3 = 21/(16 pi h^3)`` (Wendland 1995, Adv. Comput. Math. 4:389,
  doi:10.1007/BF02123482; Dehnen & Aly 2012, MNRAS 425:1068, doi:10.1111/j.1365-2966.2012.21439.x).
- Cubic spline: ``f = 1 - 1.5 q^2 + 0.75 q^3`` (q < 1), ``0.25 (2 - q)^3`` (1 <= q < 2),
  ``alpha_2 = 10/(7 pi h^2)``, ``alpha_3 = 1/(pi h^3)`` (Monaghan 1992, ARAA 30:543,
  doi:10.1146/annurev.aa.30.090192.002551).
"""

from __future__ import annotations

import math
from typing import Literal

import numpy as np
from numba import njit
from numpy.typing import NDArray

from ._jit import JIT

__all__ = ["KernelName", "KERNEL_IDS", "SUPPORT", "Kernel", "kernel_alpha"]

KernelName = Literal["wendland", "cubic"]
#: Integer ids used inside jitted code only (never in the public API).
KERNEL_IDS: dict[str, int] = {"wendland": 0, "cubic": 1}
#: Support radius in units of h.
SUPPORT: float = 2.0


def kernel_alpha(kernel: KernelName, dim: int, h: float) -> float:
    """Normalisation constant alpha_d of a kernel (1/m^dim).

    Args:
        kernel: ``"wendland"`` or ``"cubic"``.
        dim: 2 or 3.
        h: smoothing length (m), > 0.

    Raises:
        ValueError: unknown kernel, dim not in {2, 3} or h <= 0.
    """
    if kernel not in KERNEL_IDS:
        raise ValueError(f"kernel must be one of {tuple(KERNEL_IDS)}, got {kernel!r}")
    if dim not in (2, 3):
        raise ValueError(f"dim must be 2 or 3, got {dim!r}")
    if not (h > 0 and math.isfinite(h)):
        raise ValueError(f"h must be a positive finite length (m), got {h!r}")
    if kernel == "wendland":
        return 7.0 / (4.0 * math.pi * h**2) if dim == 2 else 21.0 / (16.0 * math.pi * h**3)
    return 10.0 / (7.0 * math.pi * h**2) if dim == 2 else 1.0 / (math.pi * h**3)


@njit(**JIT)
def _shape(q: float, kind: int) -> float:
    """Dimensionless kernel shape f(q); zero for q >= 2."""
    if q >= 2.0:
        return 0.0
    if kind == 0:
        t = 1.0 - 0.5 * q
        t2 = t * t
        return t2 * t2 * (2.0 * q + 1.0)
    if q < 1.0:
        return 1.0 - 1.5 * q * q + 0.75 * q * q * q
    t = 2.0 - q
    return 0.25 * t * t * t


@njit(**JIT)
def _gradshape(q: float, kind: int) -> float:
    """f'(q)/q, so that grad_i W_ij = x_ij alpha g(q) / h^2; zero for q >= 2."""
    if q >= 2.0:
        return 0.0
    if kind == 0:
        t = 1.0 - 0.5 * q
        return -5.0 * t * t * t
    if q < 1.0:
        return -3.0 + 2.25 * q
    t = 2.0 - q
    return -0.75 * t * t / q


@njit(**JIT)
def _w_array(r, h, alpha, kind):
    out = np.empty(r.shape[0])
    for k in range(r.shape[0]):
        out[k] = alpha * _shape(r[k] / h, kind)
    return out


@njit(**JIT)
def _grad_array(xij, h, alpha, kind):
    n = xij.shape[0]
    d = xij.shape[1]
    out = np.empty((n, d))
    for k in range(n):
        r2 = 0.0
        for c in range(d):
            r2 += xij[k, c] * xij[k, c]
        fac = alpha * _gradshape(math.sqrt(r2) / h, kind) / (h * h)
        for c in range(d):
            out[k, c] = fac * xij[k, c]
    return out


class Kernel:
    """A smoothing kernel of given name, dimension and smoothing length (vectorised).

    Args:
        name: ``"wendland"`` (default in :class:`sphfsi.SPHConfig`) or ``"cubic"``.
        dim: 2 or 3.
        h: smoothing length (m); the support radius is ``2 h``.

    Example:
        >>> k = Kernel("wendland", 2, 0.013)
        >>> w = k.w(np.array([0.0, 0.01]))
    """

    def __init__(self, name: KernelName, dim: int, h: float) -> None:
        self.alpha = kernel_alpha(name, dim, h)
        self.name = name
        self.dim = int(dim)
        self.h = float(h)
        self.kind = KERNEL_IDS[name]

    @property
    def radius(self) -> float:
        """Support radius 2h (m)."""
        return SUPPORT * self.h

    def w(self, r: NDArray[np.float64]) -> NDArray[np.float64]:
        """Kernel value W(r) (1/m^dim) at distances r (m), any shape."""
        r = np.asarray(r, dtype=np.float64)
        if np.any(r < 0):
            raise ValueError("r must be >= 0 (distances)")
        return _w_array(np.ascontiguousarray(r.ravel()), self.h, self.alpha, self.kind).reshape(
            r.shape
        )

    def dwdr(self, r: NDArray[np.float64]) -> NDArray[np.float64]:
        """Radial derivative dW/dr (1/m^(dim+1)) at distances r (m)."""
        r = np.asarray(r, dtype=np.float64).ravel()
        g = _grad_array(np.ascontiguousarray(r[:, None]), self.h, self.alpha, self.kind)
        return g[:, 0].reshape(np.shape(r))

    def grad(self, xij: NDArray[np.float64]) -> NDArray[np.float64]:
        """grad_i W_ij for separation vectors x_ij = x_i - x_j, shape (n, dim) (1/m^(dim+1))."""
        xij = np.ascontiguousarray(xij, dtype=np.float64)
        if xij.ndim != 2 or xij.shape[1] != self.dim:
            raise ValueError(f"xij must have shape (n, {self.dim}), got {xij.shape}")
        return _grad_array(xij, self.h, self.alpha, self.kind)
