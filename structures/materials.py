"""Solid materials as small UFL functions (total Lagrangian).

Each material gives the stored energy density ψ(F) (J/m³) of the deformation gradient
F = I + ∇u and the first Piola-Kirchhoff stress P = ∂ψ/∂F (Pa), taken with ``ufl.diff``
so that tangents come from ``ufl.derivative`` only. In 2D the kinematics are plane strain
(F₃₃ = 1); :class:`LinearElastic` also offers plane stress (λ* = 2λμ/(λ + 2μ)).

- :class:`LinearElastic`: ψ = ½ λ (tr ε)² + μ ε:ε, ε = sym(F − I) (small strain).
- :class:`StVenantKirchhoff`: ψ = ½ λ (tr E)² + μ E:E, E = ½(FᵀF − I); S = λ tr E I + 2μE,
  P = F S.
- :class:`NeoHookean`: ψ = μ/2 (I_C − d − 2 ln J) + λ/2 (ln J)² (compressible, e.g.
  Bonet & Wood, Nonlinear Continuum Mechanics for FEA, 2nd ed., §6.4.3).

Lamé parameters from (E, ν): λ = Eν/((1 + ν)(1 − 2ν)), μ = E/(2(1 + ν)).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import ufl

__all__ = [
    "Material",
    "LinearElastic",
    "StVenantKirchhoff",
    "NeoHookean",
    "lame",
    "linear_elastic",
    "st_venant_kirchhoff",
    "neo_hookean",
]

Plane = Literal["strain", "stress"]


def lame(E: float, nu: float) -> tuple[float, float]:
    """(λ, μ) in Pa from Young's modulus E (Pa) and Poisson's ratio ν (-)."""
    return E * nu / ((1 + nu) * (1 - 2 * nu)), E / (2 * (1 + nu))


@dataclass(frozen=True)
class Material:
    """Base: density and isotropic elastic constants.

    Attributes:
        rho: reference density ρ₀ (kg/m³).
        E: Young's modulus (Pa).
        nu: Poisson's ratio (-), in (-1, 0.5).
        plane: 2D kinematics, ``"strain"`` (default) or ``"stress"`` (linear only).
    """

    rho: float
    E: float
    nu: float
    plane: Plane = "strain"

    is_linear = False
    name = "material"

    def __post_init__(self):
        for k in ("rho", "E"):
            v = getattr(self, k)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"{k} must be positive and finite, got {v!r}")
        if not (-1.0 < self.nu < 0.5):
            raise ValueError(f"nu must be in (-1, 0.5), got {self.nu!r}")
        if self.plane not in ("strain", "stress"):
            raise ValueError(f"plane must be one of ('strain', 'stress'), got {self.plane!r}")
        if self.plane == "stress" and not self.is_linear:
            raise ValueError(
                f"plane='stress' is only available for LinearElastic, not {type(self).__name__}"
            )

    @property
    def lmbda(self) -> float:
        """First Lamé parameter λ (Pa) as used in the (2D) formulas (plane-stress λ*)."""
        lam, mu = lame(self.E, self.nu)
        if self.plane == "stress":
            return 2 * lam * mu / (lam + 2 * mu)
        return lam

    @property
    def mu(self) -> float:
        """Shear modulus μ (Pa)."""
        return lame(self.E, self.nu)[1]

    def wave_speed(self) -> float:
        """Dilatational wave speed c_d = √((λ + 2μ)/ρ₀) (m/s)."""
        return math.sqrt((self.lmbda + 2 * self.mu) / self.rho)

    # --- UFL
    def psi(self, F):
        """Stored energy density ψ(F) (J/m³)."""
        raise NotImplementedError

    def first_piola(self, F):
        """P = ∂ψ/∂F (Pa)."""
        Fv = ufl.variable(F)
        return ufl.diff(self.psi(Fv), Fv)

    def cauchy(self, F):
        """Cauchy stress σ = J⁻¹ P Fᵀ (Pa), in-plane components in 2D."""
        return self.first_piola(F) * F.T / ufl.det(F)

    def out_of_plane_stress(self, F):
        """σ₃₃ (Pa) under plane strain (2D); 0 under plane stress."""
        raise NotImplementedError

    def von_mises(self, F):
        """von Mises stress √(3/2 s:s) of the Cauchy stress (Pa), with σ₃₃ in 2D."""
        sig = self.cauchy(F)
        d = sig.ufl_shape[0]
        if d == 3:
            s = sig - ufl.tr(sig) / 3 * ufl.Identity(3)
            return ufl.sqrt(1.5 * ufl.inner(s, s))
        s33 = self.out_of_plane_stress(F)
        tr = ufl.tr(sig) + s33
        s = sig - tr / 3 * ufl.Identity(2)
        s33d = s33 - tr / 3
        return ufl.sqrt(1.5 * (ufl.inner(s, s) + s33d**2))


@dataclass(frozen=True)
class LinearElastic(Material):
    """Small-strain isotropic linear elasticity; P = σ(ε)."""

    is_linear = True
    name = "linear_elastic"

    def psi(self, F):
        d = F.ufl_shape[0]
        eps = ufl.sym(F - ufl.Identity(d))
        return 0.5 * self.lmbda * ufl.tr(eps) ** 2 + self.mu * ufl.inner(eps, eps)

    def cauchy(self, F):
        # small strain: σ = P (the J⁻¹ P Fᵀ push-forward is a higher-order effect)
        return self.first_piola(F)

    def out_of_plane_stress(self, F):
        if self.plane == "stress":
            return 0.0
        d = F.ufl_shape[0]
        eps = ufl.sym(F - ufl.Identity(d))
        return self.lmbda * ufl.tr(eps)


@dataclass(frozen=True)
class StVenantKirchhoff(Material):
    """St Venant-Kirchhoff: S = λ tr(E) I + 2μE, P = F S (large rotations, small strains)."""

    name = "st_venant_kirchhoff"

    def psi(self, F):
        d = F.ufl_shape[0]
        E = 0.5 * (F.T * F - ufl.Identity(d))
        return 0.5 * self.lmbda * ufl.tr(E) ** 2 + self.mu * ufl.inner(E, E)

    def out_of_plane_stress(self, F):
        d = F.ufl_shape[0]
        E = 0.5 * (F.T * F - ufl.Identity(d))
        return self.lmbda * ufl.tr(E) / ufl.det(F)  # S₃₃ = λ tr E, F₃₃ = 1


@dataclass(frozen=True)
class NeoHookean(Material):
    """Compressible neo-Hookean: ψ = μ/2 (I_C − d − 2 ln J) + λ/2 (ln J)²."""

    name = "neo_hookean"

    def psi(self, F):
        d = F.ufl_shape[0]
        J = ufl.det(F)
        Ic = ufl.tr(F.T * F)
        return 0.5 * self.mu * (Ic - d - 2 * ufl.ln(J)) + 0.5 * self.lmbda * ufl.ln(J) ** 2

    def out_of_plane_stress(self, F):
        J = ufl.det(F)
        return self.lmbda * ufl.ln(J) / J  # τ₃₃ = μ(1 − 1) + λ ln J


def linear_elastic(rho: float, E: float, nu: float, *, plane: Plane = "strain") -> LinearElastic:
    """Linear elastic material (ρ₀ kg/m³, E Pa, ν -)."""
    return LinearElastic(rho, E, nu, plane)


def st_venant_kirchhoff(rho: float, E: float, nu: float) -> StVenantKirchhoff:
    """St Venant-Kirchhoff material (ρ₀ kg/m³, E Pa, ν -), plane strain in 2D."""
    return StVenantKirchhoff(rho, E, nu)


def neo_hookean(rho: float, E: float, nu: float) -> NeoHookean:
    """Compressible neo-Hookean material (ρ₀ kg/m³, E Pa, ν -), plane strain in 2D."""
    return NeoHookean(rho, E, nu)
