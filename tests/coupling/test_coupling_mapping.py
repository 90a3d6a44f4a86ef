"""Conservative mapping: total force and interface power identical on both sides."""

import numpy as np
import pytest
import scipy.sparse as sp

from coupling.mapping import ConservativeMapping, Mapping


def _p1_triangle_mapping(rng, n_points=200):
    """P1 basis of a 2-D mesh of 2×3×3 triangles on [0,1]², at random points in it."""
    m = 3
    xs = np.linspace(0.0, 1.0, m + 1)
    nodes = np.array([(x, y) for y in xs for x in xs])
    tris = []
    for j in range(m):
        for i in range(m):
            a, b, c, d = (
                j * (m + 1) + i,
                j * (m + 1) + i + 1,
                (j + 1) * (m + 1) + i,
                (j + 1) * (m + 1) + i + 1,
            )
            tris += [(a, b, d), (a, d, c)]
    rows, cols, vals = [], [], []
    for p in range(n_points):
        t = tris[rng.integers(len(tris))]
        lam = rng.dirichlet([1.0, 1.0, 1.0])  # barycentric = the P1 basis values
        rows += [p] * 3
        cols += list(t)
        vals += list(lam)
    N = sp.csr_matrix((vals, (rows, cols)), shape=(n_points, len(nodes)))
    return ConservativeMapping(N)


@pytest.fixture
def mapping():
    return _p1_triangle_mapping(np.random.default_rng(42))


def test_is_a_mapping(mapping):
    assert isinstance(mapping, Mapping)
    assert (mapping.n_points, mapping.n_nodes) == (200, 16)


def test_total_force_identical_on_both_sides(mapping):
    rng = np.random.default_rng(1)
    F = rng.normal(size=(mapping.n_points, 2)) * 1e3  # N
    f = mapping.loads(F)
    np.testing.assert_allclose(
        f.sum(axis=0), F.sum(axis=0), rtol=1e-13, atol=1e-13 * np.abs(F).sum()
    )


def test_interface_power_identical_on_both_sides(mapping):
    rng = np.random.default_rng(2)
    F = rng.normal(size=(mapping.n_points, 2))
    v = rng.normal(size=(mapping.n_nodes, 2))
    p_fluid = np.sum(F * mapping.motion(v))  # F · (N v)
    p_solid = np.sum(mapping.loads(F) * v)  # (Nᵀ F) · v
    assert p_fluid == pytest.approx(p_solid, rel=1e-13, abs=1e-13 * np.abs(F).sum())


def test_rigid_motion_is_reproduced(mapping):
    """Rows summing to one: a uniform nodal translation moves every point alike."""
    u = np.tile([0.1, -0.2], (mapping.n_nodes, 1))
    np.testing.assert_allclose(mapping.motion(u), np.tile([0.1, -0.2], (200, 1)), rtol=1e-14)


def test_shape_errors_name_the_expected_shape(mapping):
    with pytest.raises(ValueError, match=r"\(16, dim\)"):
        mapping.motion(np.zeros((15, 2)))
    with pytest.raises(ValueError, match=r"\(200, dim\)"):
        mapping.loads(np.zeros(200))


def test_partition_of_unity_is_checked_and_zero_rows_are_inactive():
    with pytest.raises(ValueError, match=r"worst row 1 sums to 0.9"):
        ConservativeMapping(np.array([[0.5, 0.5], [0.4, 0.5]]))
    m = ConservativeMapping(np.array([[0.5, 0.5], [0.0, 0.0]]))  # point 1 inactive
    np.testing.assert_array_equal(m.loads(np.array([[1.0], [5.0]])), [[0.5], [0.5]])
    ConservativeMapping(np.array([[0.4, 0.5]]), check_partition_of_unity=False)
    with pytest.raises(ValueError, match="non-finite"):
        ConservativeMapping(np.array([[np.nan, 1.0]]))
