"""Equations of state of weakly compressible water.

- Tait (Batchelor 1967; Monaghan 1994, JCP 110:399, doi:10.1006/jcph.1994.1034):
  ``p = B ((rho/rho0)**gamma - 1)``, ``B = c0**2 rho0 / gamma``, gamma = 7.
- Linear: ``p = c0**2 (rho - rho0)``.
Both have sound speed c0 at rho = rho0. The inverses give the density of a prescribed
pressure (hydrostatic start, Adami wall density).
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from numba import njit
from numpy.typing import ArrayLike, NDArray

from ._jit import JIT

__all__ = ["EOSName", "EOS_IDS", "pressure", "density"]

EOSName = Literal["tait", "linear"]
EOS_IDS: dict[str, int] = {"tait": 0, "linear": 1}


@njit(**JIT)
def _p_of_rho(rho: float, rho0: float, c0: float, gamma: float, kind: int) -> float:
    if kind == 0:
        x = rho / rho0
        if gamma == 7.0:  # three multiplications instead of a pow() call per particle
            x2 = x * x
            xg = x2 * x2 * x2 * x
        else:
            xg = x**gamma
        return c0 * c0 * rho0 / gamma * (xg - 1.0)
    return c0 * c0 * (rho - rho0)


@njit(**JIT)
def _rho_of_p(p: float, rho0: float, c0: float, gamma: float, kind: int) -> float:
    if kind == 0:
        b = c0 * c0 * rho0 / gamma
        # p <= -B has no density; keep the wall density positive in strong suction.
        s = 1.0 + p / b
        if s < 1e-3:
            s = 1e-3
        return rho0 * s ** (1.0 / gamma)
    return rho0 + p / (c0 * c0)


def _check(eos: str, rho0: float, c0: float, gamma: float) -> int:
    if eos not in EOS_IDS:
        raise ValueError(f"eos must be one of {tuple(EOS_IDS)}, got {eos!r}")
    if not rho0 > 0:
        raise ValueError(f"rho0 must be > 0 (kg/m^3), got {rho0!r}")
    if not c0 > 0:
        raise ValueError(f"c0 must be > 0 (m/s), got {c0!r}")
    if not gamma >= 1:
        raise ValueError(f"gamma must be >= 1, got {gamma!r}")
    return EOS_IDS[eos]


def pressure(
    rho: ArrayLike, *, rho0: float, c0: float, eos: EOSName = "tait", gamma: float = 7.0
) -> NDArray[np.float64]:
    """Pressure (Pa) of density ``rho`` (kg/m^3)."""
    kind = _check(eos, rho0, c0, gamma)
    rho = np.asarray(rho, dtype=np.float64)
    if kind == 0:
        return c0**2 * rho0 / gamma * ((rho / rho0) ** gamma - 1.0)
    return c0**2 * (rho - rho0)


def density(
    p: ArrayLike, *, rho0: float, c0: float, eos: EOSName = "tait", gamma: float = 7.0
) -> NDArray[np.float64]:
    """Density (kg/m^3) of pressure ``p`` (Pa); the inverse of :func:`pressure`.

    Raises:
        ValueError: for Tait, if some p <= -B (no real density).
    """
    kind = _check(eos, rho0, c0, gamma)
    p = np.asarray(p, dtype=np.float64)
    if kind == 0:
        b = c0**2 * rho0 / gamma
        if np.any(p <= -b):
            raise ValueError(f"p must be > -B = {-b:.6g} Pa for the Tait EOS")
        return rho0 * (1.0 + p / b) ** (1.0 / gamma)
    return rho0 + p / c0**2
