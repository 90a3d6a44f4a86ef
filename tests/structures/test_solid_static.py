"""Verification of the static solve: patch test, cantilever vs Euler-Bernoulli, materials."""

import math

import numpy as np
import pytest
from beam_params import E, H, L, NU, RHO

import structures as S
from structures import meshes
from structures.output import von_mises_function


@pytest.mark.parametrize("degree", [1, 2])
@pytest.mark.parametrize("cell", ["triangle", "quadrilateral"])
def test_patch_uniaxial_traction_is_exact(cell, degree):
    """Uniform traction σ0 on the right, rollers left/bottom: u linear, exact to round-off.

    Plane strain: ε_xx = σ0 (1 − ν²)/E, ε_yy = −σ0 ν (1 + ν)/E.
    """
    sm = meshes.rectangle(1.0, 0.5, 0.2, cell=cell)
    E_, nu, s0 = 2.0e9, 0.3, 1.0e6
    mat = S.LinearElastic(1000.0, E_, nu)
    s = S.Solid(sm, mat, degree=degree,
                bcs=[S.Clamped("left", (0,)), S.Clamped("bottom", (1,))],
                tractions=[S.Traction("right", (s0, 0.0))])
    s.solve_static()
    x = s.V.tabulate_dof_coordinates()[:, :2]
    exx, eyy = s0 * (1 - nu**2) / E_, -s0 * nu * (1 + nu) / E_
    exact = np.column_stack([exx * x[:, 0], eyy * x[:, 1]])
    u = s.u.x.array.reshape(-1, 2)
    assert np.max(np.abs(u - exact)) < 1e-11 * np.max(np.abs(exact))
    # von Mises of σ = diag(σ0, 0, νσ0): σ0 √(1 − ν + ν²)
    vm = von_mises_function(s).x.array
    assert np.allclose(vm, s0 * math.sqrt(1 - nu + nu**2), rtol=1e-9)


def test_plane_stress_patch():
    sm = meshes.rectangle(1.0, 0.5, 0.25)
    E_, nu, s0 = 2.0e9, 0.3, 1.0e6
    s = S.Solid(sm, S.LinearElastic(1000.0, E_, nu, plane="stress"),
                bcs=[S.Clamped("left", (0,)), S.Clamped("bottom", (1,))],
                tractions=[S.Traction("right", (s0, 0.0))])
    s.solve_static()
    x = s.V.tabulate_dof_coordinates()[:, :2]
    u = s.u.x.array.reshape(-1, 2)
    assert np.allclose(u[:, 0], s0 / E_ * x[:, 0], rtol=0, atol=1e-15)
    assert np.allclose(u[:, 1], -nu * s0 / E_ * x[:, 1], rtol=0, atol=1e-15)


def _tip(solid, sm):
    return S.PointEvaluator(solid, sm.points["tip"][None]).point_displacement()[0]


def test_cantilever_self_weight_vs_euler_bernoulli(strip_coarse):
    """δ = q L⁴/(8 E I), q = ρ g H: within 1 % at the coarse P2 mesh (2 cells thick).

    (Timoshenko shear adds 0.8 (H/L)² = 0.2 %; the validation mesh H/4 gives 0.2 %.)
    """
    g = -1.0
    s = S.Solid(strip_coarse, S.LinearElastic(RHO, E, NU), degree=2,
                bcs=[S.Clamped("clamped")], gravity=[0.0, g])
    s.solve_static()
    I = H**3 / 12
    delta = RHO * H * g * L**4 / (8 * E * I)
    uy = _tip(s, strip_coarse)[1]
    assert abs(uy / delta - 1) < 0.01


def test_cantilever_tip_load_through_nodal_forces(strip_coarse):
    """A point force at the tip applied as Nᵀ F: δ = P L³/(3 E I) within 1 %."""
    s = S.Solid(strip_coarse, S.LinearElastic(RHO, E, NU), degree=2,
                bcs=[S.Clamped("clamped")])
    ev = S.PointEvaluator(s, strip_coarse.points["tip"][None])
    P = -1.0
    ev.apply_point_forces(np.array([[0.0, P]]))
    s.solve_static()
    delta = P * L**3 / (3 * E * H**3 / 12)
    assert abs(ev.point_displacement()[0, 1] / delta - 1) < 0.01


def test_cantilever_first_eigenfrequency(strip_coarse):
    """f1 = 1.8751²/(2π) √(EI/(ρA L⁴)) within 1 % (P2, coarse mesh)."""
    from structures.modal import eigenfrequencies

    s = S.Solid(strip_coarse, S.LinearElastic(RHO, E, NU), degree=2, bcs=[S.Clamped("clamped")])
    f = eigenfrequencies(s, 1)[0]
    f_eb = 1.875104068711961**2 / (2 * math.pi) * math.sqrt(E * H**3 / 12 / (RHO * H * L**4))
    assert abs(f / f_eb - 1) < 0.01


@pytest.mark.parametrize("mat_cls", [S.StVenantKirchhoff, S.NeoHookean])
def test_hyperelastic_small_load_matches_linear(mat_cls, strip_coarse):
    """At a tiny load every material reduces to linear elasticity (relative 1e-4)."""
    kw = dict(degree=2, bcs=[S.Clamped("clamped")], gravity=[0.0, -1e-4])
    lin = S.Solid(strip_coarse, S.LinearElastic(RHO, E, 0.3), **kw)
    lin.solve_static()
    nl = S.Solid(strip_coarse, mat_cls(RHO, E, 0.3), **kw)
    nl.solve_static()
    a, b = _tip(lin, strip_coarse), _tip(nl, strip_coarse)
    assert abs(b[1] / a[1] - 1) < 1e-4


def test_svk_large_deflection_newton_converges(strip_coarse):
    """A load giving δ ~ L/4 under linear theory: SVK Newton converges and stiffens."""
    kw = dict(degree=2, bcs=[S.Clamped("clamped")], gravity=[0.0, -4.0])
    s = S.Solid(strip_coarse, S.StVenantKirchhoff(RHO, E, NU), **kw)
    its = s.solve_static(load_steps=2)
    assert its < 20
    lin = -4.0 * RHO * H * L**4 / (8 * E * H**3 / 12)
    uy = _tip(s, strip_coarse)[1]
    assert lin < uy < 0  # geometric stiffening/shortening: smaller than linear


def test_material_validation():
    with pytest.raises(ValueError, match="nu must be in"):
        S.LinearElastic(1000.0, 1e6, 0.5)
    with pytest.raises(ValueError, match="plane='stress' is only available"):
        S.StVenantKirchhoff(1000.0, 1e6, 0.3, plane="stress")
    with pytest.raises(ValueError, match="rho must be positive"):
        S.NeoHookean(-1.0, 1e6, 0.3)
    lam, mu = S.materials.lame(1.0, 0.25)
    assert np.isclose(lam, 0.4) and np.isclose(mu, 0.4)


def test_unknown_boundary_in_condition(strip_coarse):
    with pytest.raises(ValueError, match="boundary 'wall' does not exist"):
        S.Solid(strip_coarse, S.LinearElastic(RHO, E, NU), bcs=[S.Clamped("wall")])
    with pytest.raises(ValueError, match="degree must be one of"):
        S.Solid(strip_coarse, S.LinearElastic(RHO, E, NU), degree=3)
    with pytest.raises(ValueError, match="gravity must have shape"):
        S.Solid(strip_coarse, S.LinearElastic(RHO, E, NU), gravity=[0, 0, 1])


@pytest.mark.parametrize("cell", ["tetrahedron", "hexahedron"])
def test_patch_3d_uniaxial(cell):
    """3D: traction σ0 on xmax, rollers on xmin/ymin/zmin: ε_xx = σ0/E, ε_yy = ε_zz = −ν σ0/E."""
    sm = meshes.box(1.0, 0.4, 0.2, 0.2, cell=cell)
    E_, nu, s0 = 2.0e9, 0.3, 1.0e6
    s = S.Solid(sm, S.LinearElastic(1000.0, E_, nu),
                bcs=[S.Clamped("xmin", (0,)), S.Clamped("ymin", (1,)), S.Clamped("zmin", (2,))],
                tractions=[S.Traction("xmax", (s0, 0.0, 0.0))])
    s.solve_static()
    x = s.V.tabulate_dof_coordinates()
    exact = np.column_stack([s0 / E_ * x[:, 0], -nu * s0 / E_ * x[:, 1], -nu * s0 / E_ * x[:, 2]])
    u = s.u.x.array.reshape(-1, 3)
    assert np.max(np.abs(u - exact)) < 1e-11 * np.max(np.abs(exact))
    vm = von_mises_function(s).x.array
    assert np.allclose(vm, s0, rtol=1e-9)
