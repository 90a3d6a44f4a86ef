"""Cell-linked-list neighbour search (Hockney & Eastwood 1988; Monaghan 2005 §3).

Particles are binned in a Cartesian grid of cells of size >= 2h by a counting sort, which
gives ``cell_start`` (ncells + 1 offsets) and ``order`` (particle indices sorted by cell).
A particle's neighbours lie in its own and the 3^d adjacent cells; in the linear cell index
``(cz * ncy + cy) * ncx + cx`` the three cells of one x-row are contiguous in ``order``, so
a stencil is 3 (2D) or 9 (3D) contiguous ranges. Positions are stored as (n, 3) arrays
(z = 0 in 2D) so that one code serves both dimensions.

The grid covers the bounding box of all particles every step; if that would need more than
``max_cells`` cells (a particle thrown far away), the cells are enlarged instead, which keeps
the search exact and only costs speed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit, prange
from numpy.typing import NDArray

from ._jit import JIT, JIT_PARALLEL

__all__ = ["Grid", "make_grid", "bin_particles", "neighbour_pairs"]


@dataclass(frozen=True)
class Grid:
    """A Cartesian cell grid: origin (m, length 3), cell size (m), cell counts (length 3)."""

    origin: NDArray[np.float64]
    cell: float
    shape: tuple[int, int, int]

    @property
    def n_cells(self) -> int:
        """Number of cells."""
        return self.shape[0] * self.shape[1] * self.shape[2]


@njit(**JIT)
def _bbox(x, n, lo, hi):
    for k in range(n):
        for c in range(3):
            v = x[k, c]
            if v < lo[c]:
                lo[c] = v
            if v > hi[c]:
                hi[c] = v


def make_grid(
    arrays: list[NDArray[np.float64]],
    radius: float,
    dim: int,
    max_cells: int | None = None,
    clip: tuple[NDArray[np.float64], NDArray[np.float64]] | None = None,
) -> Grid:
    """Grid of cells of size >= ``radius`` covering all positions in ``arrays`` ((n, 3) each).

    With ``clip = (lo, hi)`` the grid covers at most that box: particles outside are binned
    in the edge cells, which keeps every pair with at least one partner inside exact (a drop
    that leaves the tank far behind only interacts with drops near it approximately).
    """
    lo = np.full(3, np.inf)
    hi = np.full(3, -np.inf)
    for a in arrays:
        if a.shape[0]:
            _bbox(a, a.shape[0], lo, hi)
    if not np.all(np.isfinite(lo[:dim])):
        lo[:] = 0.0
        hi[:] = 0.0
    if clip is not None:
        lo = np.maximum(lo, clip[0])
        hi = np.minimum(hi, clip[1])
        hi = np.maximum(hi, lo)
    lo[dim:] = 0.0
    hi[dim:] = 0.0
    n_total = sum(a.shape[0] for a in arrays)
    if max_cells is None:
        max_cells = 16 * n_total + 4096
    cell = float(radius)
    ext = hi - lo
    while True:
        shape = tuple(int(math.floor(ext[c] / cell)) + 1 if c < dim else 1 for c in range(3))
        if shape[0] * shape[1] * shape[2] <= max_cells:
            break
        cell *= 1.5
    return Grid(origin=lo.copy(), cell=cell, shape=shape)  # type: ignore[arg-type]


@njit(**JIT)
def _cell_of(x, k, ox, oy, oz, inv, ncx, ncy, ncz):
    cx = int((x[k, 0] - ox) * inv)
    cy = int((x[k, 1] - oy) * inv)
    cz = int((x[k, 2] - oz) * inv)
    cx = min(max(cx, 0), ncx - 1)
    cy = min(max(cy, 0), ncy - 1)
    cz = min(max(cz, 0), ncz - 1)
    return cx, cy, cz


@njit(**JIT_PARALLEL)
def _cell_ids(x, n, ox, oy, oz, inv, ncx, ncy, ncz, cell_id):
    """Linear cell index of every particle (parallel)."""
    for k in prange(n):
        cx, cy, cz = _cell_of(x, k, ox, oy, oz, inv, ncx, ncy, ncz)
        cell_id[k] = (cz * ncy + cy) * ncx + cx


@njit(**JIT)
def _count_sort(n, ncell, cell_id, cell_start, order, fill):
    """Counting sort by cell id: cell_start (ncell + 1 offsets) and a stable order."""
    for c in range(ncell + 1):
        cell_start[c] = 0
    for k in range(n):
        cell_start[cell_id[k] + 1] += 1
    for c in range(ncell):
        cell_start[c + 1] += cell_start[c]
    for c in range(ncell):
        fill[c] = cell_start[c]
    for k in range(n):
        c = cell_id[k]
        order[fill[c]] = k
        fill[c] += 1


def _bin(x, n, ox, oy, oz, inv, ncx, ncy, ncz, cell_start, order, cell_id, fill):
    """Bin n particles: cell ids (parallel), then a serial counting sort."""
    _cell_ids(x, n, ox, oy, oz, inv, ncx, ncy, ncz, cell_id)
    _count_sort(n, ncx * ncy * ncz, cell_id, cell_start, order, fill)


class CellList:
    """Binned particles of one set on a :class:`Grid` (reused buffers, no per-step allocation
    unless the grid grows)."""

    def __init__(self) -> None:
        self.cell_start = np.zeros(1, dtype=np.int64)
        self.fill = np.zeros(1, dtype=np.int64)
        self.order = np.zeros(0, dtype=np.int64)
        self.cell_id = np.zeros(0, dtype=np.int64)

    def build(self, grid: Grid, x: NDArray[np.float64]) -> None:
        """Bin positions x (n, 3) on grid."""
        n = x.shape[0]
        if self.cell_start.shape[0] < grid.n_cells + 1:
            self.cell_start = np.zeros(int(grid.n_cells * 1.25) + 1, dtype=np.int64)
            self.fill = np.zeros_like(self.cell_start)
        if self.order.shape[0] != n:
            self.order = np.zeros(n, dtype=np.int64)
            self.cell_id = np.zeros(n, dtype=np.int64)
        o = grid.origin
        _bin(x, n, o[0], o[1], o[2], 1.0 / grid.cell, *grid.shape, self.cell_start, self.order,
             self.cell_id, self.fill)


def bin_particles(grid: Grid, x: NDArray[np.float64]) -> CellList:
    """Bin positions x (n, 3) on grid; returns a :class:`CellList`."""
    cl = CellList()
    cl.build(grid, np.ascontiguousarray(x, dtype=np.float64))
    return cl


@njit(**JIT_PARALLEL)
def _count_pairs(xi, xj, r2max, ox, oy, oz, inv, ncx, ncy, ncz, cs, order, same, counts):
    for i in prange(xi.shape[0]):
        cx, cy, cz = _cell_of(xi, i, ox, oy, oz, inv, ncx, ncy, ncz)
        cnt = 0
        for z in range(max(cz - 1, 0), min(cz + 2, ncz)):
            for y in range(max(cy - 1, 0), min(cy + 2, ncy)):
                base = (z * ncy + y) * ncx
                for kk in range(cs[base + max(cx - 1, 0)], cs[base + min(cx + 1, ncx - 1) + 1]):
                    j = order[kk]
                    if same and j == i:
                        continue
                    d0 = xi[i, 0] - xj[j, 0]
                    d1 = xi[i, 1] - xj[j, 1]
                    d2 = xi[i, 2] - xj[j, 2]
                    if d0 * d0 + d1 * d1 + d2 * d2 < r2max:
                        cnt += 1
        counts[i] = cnt


@njit(**JIT_PARALLEL)
def _fill_pairs(xi, xj, r2max, ox, oy, oz, inv, ncx, ncy, ncz, cs, order, same, offs, nbr):
    for i in prange(xi.shape[0]):
        cx, cy, cz = _cell_of(xi, i, ox, oy, oz, inv, ncx, ncy, ncz)
        p = offs[i]
        for z in range(max(cz - 1, 0), min(cz + 2, ncz)):
            for y in range(max(cy - 1, 0), min(cy + 2, ncy)):
                base = (z * ncy + y) * ncx
                for kk in range(cs[base + max(cx - 1, 0)], cs[base + min(cx + 1, ncx - 1) + 1]):
                    j = order[kk]
                    if same and j == i:
                        continue
                    d0 = xi[i, 0] - xj[j, 0]
                    d1 = xi[i, 1] - xj[j, 1]
                    d2 = xi[i, 2] - xj[j, 2]
                    if d0 * d0 + d1 * d1 + d2 * d2 < r2max:
                        nbr[p] = j
                        p += 1


def neighbour_pairs(
    xi: NDArray[np.float64],
    xj: NDArray[np.float64] | None,
    radius: float,
    grid: Grid | None = None,
) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """All pairs (i, j) with |x_i - x_j| < radius (count-then-allocate, CSR form).

    Args:
        xi: receiving positions, shape (n_i, 3) (m).
        xj: contributing positions, shape (n_j, 3), or None for xj = xi without self-pairs.
        radius: search radius (m), > 0.
        grid: grid covering both sets with cell >= radius (built if None).

    Returns:
        ``(offsets, neighbours)``: neighbours of i are ``neighbours[offsets[i]:offsets[i+1]]``.
    """
    if not radius > 0:
        raise ValueError(f"radius must be > 0 (m), got {radius!r}")
    xi = np.ascontiguousarray(xi, dtype=np.float64)
    same = xj is None
    xj = xi if xj is None else np.ascontiguousarray(xj, dtype=np.float64)
    for name, a in (("xi", xi), ("xj", xj)):
        if a.ndim != 2 or a.shape[1] != 3:
            raise ValueError(f"{name} must have shape (n, 3), got {a.shape}")
    dim = 3 if (np.any(xi[:, 2] != 0) or np.any(xj[:, 2] != 0)) else 2
    if grid is None:
        grid = make_grid([xi, xj], radius, dim)
    elif grid.cell < radius:
        raise ValueError(f"grid.cell = {grid.cell} must be >= radius = {radius}")
    cl = bin_particles(grid, xj)
    o = grid.origin
    args = (xi, xj, radius * radius, o[0], o[1], o[2], 1.0 / grid.cell, *grid.shape,
            cl.cell_start, cl.order, same)
    counts = np.zeros(xi.shape[0], dtype=np.int64)
    _count_pairs(*args, counts)
    offs = np.zeros(xi.shape[0] + 1, dtype=np.int64)
    np.cumsum(counts, out=offs[1:])
    nbr = np.empty(offs[-1], dtype=np.int64)
    _fill_pairs(*args, offs, nbr)
    return offs, nbr
