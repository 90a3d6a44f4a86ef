"""The interface side: N at points, gathered nodal values, conservative loads, outputs."""

import numpy as np
import pytest

import structures as S
from structures import meshes
from structures.output import PointSeries, XDMFWriter


def _points(rng, n, lo, hi, boundary=()):
    p = rng.uniform(lo, hi, size=(n, len(lo)))
    return np.vstack([p, np.asarray(boundary, float).reshape(-1, len(lo))]) if boundary else p


@pytest.fixture(scope="module", params=["triangle", "quadrilateral"])
def rect(request):
    return meshes.rectangle(1.0, 0.5, 0.15, cell=request.param)


@pytest.mark.parametrize("degree", [1, 2])
def test_N_reproduces_linear_fields_exactly(rect, degree):
    s = S.Solid(rect, S.LinearElastic(1000.0, 1e6, 0.3), degree=degree,
                bcs=[S.Clamped("left")])
    rng = np.random.default_rng(0)
    pts = _points(rng, 50, [0, 0], [1, 0.5], boundary=[[0, 0], [1, 0.5], [0.5, 0.5], [1, 0.2]])
    s.u.interpolate(lambda x: np.vstack([1 + 2 * x[0] - 3 * x[1], -0.5 + 0.25 * x[0] + x[1]]))
    ev = S.PointEvaluator(s, pts)
    exact = np.column_stack([1 + 2 * pts[:, 0] - 3 * pts[:, 1],
                             -0.5 + 0.25 * pts[:, 0] + pts[:, 1]])
    assert np.max(np.abs(ev.point_displacement() - exact)) < 1e-13
    assert ev.N.shape == (len(pts), ev.dofs.size)
    assert np.allclose(ev.N.sum(axis=1), 1.0, atol=1e-14)  # partition of unity
    if degree == 2:  # P2/Q2 also reproduce quadratics
        s.u.interpolate(lambda x: np.vstack([x[0] ** 2 - x[0] * x[1], x[1] ** 2]))
        q = np.column_stack([pts[:, 0] ** 2 - pts[:, 0] * pts[:, 1], pts[:, 1] ** 2])
        assert np.max(np.abs(ev.point_displacement() - q)) < 1e-13


def test_velocity_and_acceleration_are_read_too(rect):
    s = S.Solid(rect, S.LinearElastic(1000.0, 1e6, 0.3), bcs=[S.Clamped("left")])
    s.v.interpolate(lambda x: np.vstack([x[0], 0 * x[0] + 2]))
    s.a.interpolate(lambda x: np.vstack([0 * x[0] - 1, x[1]]))
    pts = np.array([[0.3, 0.2], [0.9, 0.45]])
    ev = S.PointEvaluator(s, pts)
    assert np.allclose(ev.point_velocity(), np.column_stack([pts[:, 0], [2, 2]]))
    assert np.allclose(ev.point_acceleration(), np.column_stack([[-1, -1], pts[:, 1]]))


def test_total_force_and_power_are_conserved(rect):
    s = S.Solid(rect, S.LinearElastic(1000.0, 1e6, 0.3), degree=2, bcs=[S.Clamped("left")])
    rng = np.random.default_rng(1)
    ev = S.PointEvaluator(s, _points(rng, 40, [0, 0], [1, 0.5]))
    F = rng.standard_normal((40, 2))
    f = ev.nodal_forces(F)
    assert np.allclose(f.sum(axis=0), F.sum(axis=0), rtol=0, atol=1e-13)  # 1ᵀNᵀF = ΣF
    v = rng.standard_normal((ev.dofs.size, 2))
    assert np.isclose(np.sum(F * (ev.N @ v)), np.sum(f * v), rtol=1e-13)  # F·(Nv) = (NᵀF)·v


def test_points_outside_the_mesh_are_an_error(rect):
    s = S.Solid(rect, S.LinearElastic(1000.0, 1e6, 0.3), bcs=[S.Clamped("left")])
    with pytest.raises(ValueError, match=r"2 of 3 points lie outside the mesh, e\.g\. point 1"):
        S.PointEvaluator(s, np.array([[0.5, 0.25], [1.5, 0.1], [0.2, -0.3]]))
    with pytest.raises(ValueError, match=r"points must have shape \(n, 2\)"):
        S.PointEvaluator(s, np.zeros((3, 3)))


def test_set_nodal_forces_validates_and_replaces(rect):
    s = S.Solid(rect, S.LinearElastic(1000.0, 1e6, 0.3), bcs=[S.Clamped("left")])
    ev = S.PointEvaluator(s, np.array([[1.0, 0.25]]))
    with pytest.raises(ValueError, match="f must have shape"):
        s.set_nodal_forces(ev.dofs, np.zeros((ev.dofs.size, 3)))
    with pytest.raises(ValueError, match="dofs must be in"):
        s.set_nodal_forces(np.array([10**9]), np.zeros((1, 2)))
    ev.apply_point_forces(np.array([[0.0, -2.0]]))
    ev.apply_point_forces(np.array([[0.0, -1.0]]))  # replaces, does not add
    assert np.isclose(s._f_nodal.sum(), -1.0)


def test_boundary_dofs_coordinates(rect):
    s = S.Solid(rect, S.LinearElastic(1000.0, 1e6, 0.3), degree=2, bcs=[S.Clamped("left")])
    dofs, x = s.boundary_dofs("top")
    assert np.allclose(x[:, 1], 0.5) and len(np.unique(dofs)) == len(dofs)
    # evaluating at the boundary dof coordinates gives exactly the nodal values
    s.u.interpolate(lambda x: np.vstack([np.sin(3 * x[0]), x[0] * x[1]]))
    ev = S.PointEvaluator(s, x)
    u_nodes = dict(zip(ev.dofs.tolist(), ev.displacement()))
    assert np.allclose(ev.point_displacement(), np.array([u_nodes[d] for d in dofs]), atol=1e-13)
    with pytest.raises(ValueError, match="does not exist"):
        s.boundary_dofs("wetted")


def test_3d_point_evaluation():
    sm = meshes.box(1.0, 0.2, 0.1, 0.1)
    s = S.Solid(sm, S.LinearElastic(1000.0, 1e6, 0.3), bcs=[S.Clamped("xmin")])
    s.u.interpolate(lambda x: np.vstack([x[0] + x[2], x[1], 2 * x[2]]))
    pts = np.array([[0.5, 0.1, 0.05], [1.0, 0.2, 0.1]])
    ev = S.PointEvaluator(s, pts)
    assert np.allclose(ev.point_displacement(),
                       np.column_stack([pts[:, 0] + pts[:, 2], pts[:, 1], 2 * pts[:, 2]]))


def test_outputs_xdmf_and_point_series(tmp_path):
    sm = meshes.clamped_strip(1.0, 0.05, 0.025)
    s = S.Solid(sm, S.LinearElastic(1000.0, 1e7, 0.0), degree=2, bcs=[S.Clamped("clamped")],
                gravity=[0.0, -1.0], integrator=S.GeneralizedAlpha(rho_inf=0.9))
    series = PointSeries(s, {"tip": sm.points["tip"]}, tmp_path / "tip.csv")
    with XDMFWriter(s, tmp_path / "solid.xdmf") as w:
        for _ in range(3):
            s.advance(0.01)
            w.write()
            series.record()
    series.close()
    assert (tmp_path / "solid.xdmf").exists() and (tmp_path / "solid.h5").exists()
    text = (tmp_path / "solid.xdmf").read_text()
    assert "von_mises_Pa" in text and "displacement" in text and "velocity" in text
    rows = (tmp_path / "tip.csv").read_text().splitlines()
    assert rows[0] == "t_s,tip_ux_m,tip_uy_m" and len(rows) == 4
    assert float(rows[-1].split(",")[2]) < 0


def test_points_slightly_outside_are_taken_within_tol():
    """Wall points on the true cylinder arc lie outside the faceted mesh: tol takes them."""
    sm = meshes.turek_hron_beam(h=0.01)
    s = S.Solid(sm, S.LinearElastic(1000.0, 1e6, 0.3), bcs=[S.Clamped("attached")])
    ang = np.linspace(-0.19, 0.19, 7)  # arc points between y = 0.19 and 0.21
    pts = np.column_stack([0.2 + 0.05 * np.cos(ang), 0.2 + 0.05 * np.sin(ang)])
    pts = pts[np.abs(pts[:, 1] - 0.2) < 0.0099]
    with pytest.raises(ValueError, match="outside the mesh"):
        S.PointEvaluator(s, pts - [1e-4, 0.0])  # default tol: outside is outside
    ev = S.PointEvaluator(s, pts, tol=1e-3)
    s.u.interpolate(lambda x: np.vstack([x[0], 2 * x[1]]))
    assert np.allclose(ev.point_displacement(), pts * [1, 2], atol=1e-12)  # linear: exact


def test_evaluator_at_boundary_selects_its_dofs(rect):
    s = S.Solid(rect, S.LinearElastic(1000.0, 1e6, 0.3), degree=2, bcs=[S.Clamped("left")])
    ev = S.PointEvaluator.at_boundary(s, "right")
    dofs, _ = s.boundary_dofs("right")
    assert np.array_equal(np.sort(ev.dofs), np.sort(dofs))
    assert np.allclose(np.sort(ev.N.toarray().max(axis=1)), 1.0)
