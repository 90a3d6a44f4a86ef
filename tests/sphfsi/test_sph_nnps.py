"""Cell-linked-list search against the O(N^2) search."""

import numpy as np
import pytest

from sphfsi.nnps import bin_particles, make_grid, neighbour_pairs

import sph_oracles as oracles


def _as_set(offs, nbr):
    return {(i, int(j)) for i in range(len(offs) - 1) for j in nbr[offs[i]:offs[i + 1]]}


@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("same", [True, False])
def test_pairs_match_brute_force(dim, same):
    rng = np.random.default_rng(dim + 10 * same)
    n = 300 if dim == 2 else 400
    xi = np.zeros((n, 3))
    xi[:, :dim] = rng.uniform(0, 1, size=(n, dim))
    xj = None
    if not same:
        xj = np.zeros((n + 17, 3))
        xj[:, :dim] = rng.uniform(-0.2, 1.1, size=(n + 17, dim))
    radius = 0.13
    offs, nbr = neighbour_pairs(xi, xj, radius)
    ref = oracles.pairs(xi, xi if same else xj, radius, same)
    assert _as_set(offs, nbr) == ref


def test_capped_grid_stays_exact():
    """A particle far away forces bigger cells; the search must stay exact."""
    rng = np.random.default_rng(3)
    x = np.zeros((200, 3))
    x[:, :2] = rng.uniform(0, 1, size=(200, 2))
    x[0, :2] = [1e4, -3e3]
    grid = make_grid([x], 0.1, 2, max_cells=1000)
    assert grid.n_cells <= 1000 and grid.cell >= 0.1
    offs, nbr = neighbour_pairs(x, None, 0.1, grid)
    assert _as_set(offs, nbr) == oracles.pairs(x, x, 0.1, True)


def test_binning_is_a_sorted_permutation():
    rng = np.random.default_rng(4)
    x = np.zeros((500, 3))
    x[:, :3] = rng.uniform(-1, 1, size=(500, 3))
    grid = make_grid([x], 0.2, 3)
    cl = bin_particles(grid, x)
    assert sorted(cl.order.tolist()) == list(range(500))
    ids = cl.cell_id[cl.order]
    assert np.all(np.diff(ids) >= 0)
    for c in np.unique(ids):
        members = cl.order[cl.cell_start[c]:cl.cell_start[c + 1]]
        assert np.all(cl.cell_id[members] == c)


def test_bad_radius():
    with pytest.raises(ValueError, match="radius"):
        neighbour_pairs(np.zeros((3, 3)), None, 0.0)


def test_clipped_grid_exact_inside():
    """Pairs with a partner inside the clip box are found exactly; outliers sit in edge cells."""
    rng = np.random.default_rng(5)
    x = np.zeros((300, 3))
    x[:, :2] = rng.uniform(0, 1, size=(300, 2))
    x[:5, :2] = [[50.0, 1.0], [50.05, 1.0], [-30, -40], [0.5, 9.0], [1.05, 0.5]]
    grid = make_grid([x], 0.1, 2, clip=(np.array([-0.2, -0.2, 0]), np.array([1.2, 1.2, 0])))
    assert grid.n_cells <= 15 * 15
    offs, nbr = neighbour_pairs(x, None, 0.1, grid)
    got = _as_set(offs, nbr)
    ref = oracles.pairs(x, x, 0.1, True)
    inside = np.all((x[:, :2] > -0.2) & (x[:, :2] < 1.2), axis=1)
    assert {p for p in got if inside[p[0]]} == {p for p in ref if inside[p[0]]}
