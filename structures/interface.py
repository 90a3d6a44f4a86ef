"""Evaluation of the solid's fields at arbitrary reference points: the matrix N.

For points X_k in the reference configuration, N[k, j] = φ_j(X_k): the Lagrange basis
functions tabulated at the points' reference coordinates in their host cells. Motion at
the points is N u (per component), loads from point forces F are nodal forces Nᵀ F. Since
Σ_j φ_j ≡ 1, 1ᵀ Nᵀ F = Σ_k F_k (total force is preserved), and F·(N v) = (Nᵀ F)·v (power is
preserved) -- the conservative pair of DESIGN.md §2.

Under MPI every point is handled by the lowest rank that owns a host cell; N, the dof list
and the gathered nodal values are identical on every rank.
"""

from __future__ import annotations

import logging

import numpy as np
import scipy.sparse as sp
from dolfinx import geometry
from mpi4py import MPI

__all__ = ["PointEvaluator"]

_log = logging.getLogger(__name__)


class PointEvaluator:
    """N for a fixed set of reference points of a :class:`structures.solid.Solid`.

    Args:
        solid: the solid (its displacement space V).
        points: (n, gdim) reference coordinates (m), inside or on the boundary of the mesh;
            identical on every rank.
        tol: distance (m) within which a point outside the mesh is taken by its closest
            cell (default 1e-10 × mesh extent). Use e.g. half the particle spacing for wall
            particles on a curved boundary that the mesh facets approximate.

    Attributes:
        N: ``scipy.sparse.csr_matrix`` (n_points, n_nodes_used).
        dofs: (n_nodes_used,) global block-dof numbers that N's columns refer to.
        points: (n, gdim) the points.
    """

    def __init__(self, solid, points: np.ndarray, *, tol: float | None = None):
        self.solid = solid
        V = solid.V
        mesh = solid.mesh
        comm: MPI.Comm = mesh.comm
        gdim = solid.gdim
        pts = np.asarray(points, dtype=float)
        if pts.ndim != 2 or pts.shape[1] != gdim:
            raise ValueError(f"points must have shape (n, {gdim}), got {pts.shape}")
        if not np.all(np.isfinite(pts)):
            raise ValueError("points contain non-finite values")
        self.points = pts.copy()
        self.points.setflags(write=False)
        n = len(pts)
        tdim = mesh.topology.dim
        n_cells_owned = mesh.topology.index_map(tdim).size_local
        x3 = np.zeros((n, 3))
        x3[:, :gdim] = pts

        # 1. candidate and colliding cells among this rank's owned cells
        host = np.full(n, -1, dtype=np.int32)
        dist = np.full(n, np.inf)  # 0 inside a cell, else the distance to the closest cell
        X = np.zeros((n, tdim))
        if n:
            tree = geometry.BoundingBoxTree(mesh, tdim)
            cand = geometry.compute_collisions(tree, x3)
            coll = geometry.compute_colliding_cells(mesh, cand, x3)
            gx = mesh.geometry.x
            gdm = mesh.geometry.dofmap
            cmap = mesh.geometry.cmap
            for k in range(n):
                cells = coll.links(k)
                cells = cells[cells < n_cells_owned]
                if len(cells):
                    host[k] = int(cells[0])
                    dist[k] = 0.0
            # points just outside (a curved boundary's facets, round-off): the closest
            # owned cell within tol; the basis is then extrapolated by at most tol
            lost = np.flatnonzero(host < 0)
            if lost.size and n_cells_owned:
                if tol is None:
                    extent = np.ptp(gx[:, :gdim], axis=0).max() if len(gx) else 1.0
                    tol = 1e-10 * extent
                owned = np.arange(n_cells_owned, dtype=np.int32)
                tree_o = geometry.BoundingBoxTree(mesh, tdim, owned)
                mid = geometry.create_midpoint_tree(mesh, tdim, owned)
                closest = geometry.compute_closest_entity(tree_o, mid, mesh, x3[lost])
                d2 = geometry.squared_distance(mesh, tdim, closest, x3[lost])
                ok = (closest >= 0) & (np.sqrt(np.maximum(d2, 0)) <= tol)
                host[lost[ok]] = closest[ok]
                dist[lost[ok]] = np.sqrt(np.maximum(d2[ok], 0))
            for k in np.flatnonzero(host >= 0):
                c = int(host[k])
                X[k] = cmap.pull_back(x3[k : k + 1, :gdim], gx[gdm.links(c), :gdim])[0]
        # 2. each point goes to the closest rank (inside: distance 0), ties to the lowest
        best = np.empty_like(dist)
        comm.Allreduce(dist, best, op=MPI.MIN)
        mine = np.where((host >= 0) & (dist <= best), comm.rank, comm.size)
        owner = np.empty_like(mine)
        comm.Allreduce(mine, owner, op=MPI.MIN)
        missing = np.flatnonzero(owner == comm.size)
        if missing.size:
            k = missing[0]
            raise ValueError(
                f"points: {missing.size} of {n} points lie outside the mesh, e.g. point {k} "
                f"at {pts[k].tolist()}"
            )
        local = np.flatnonzero(owner == comm.rank)

        # 3. tabulate the scalar basis at the reference coordinates
        el = V.element.basix_element
        if V.element.needs_dof_transformations:
            raise NotImplementedError("basis with dof transformations (degree > 2)")
        rows, cols, vals = [], [], []
        if local.size:
            phi = el.tabulate(0, X[local])[0, :, :, 0]  # (n_local, n_basis)
            imap = V.dofmap.index_map
            for i, k in enumerate(local):
                cd = V.dofmap.cell_dofs(int(host[k]))
                gd = imap.local_to_global(np.asarray(cd, dtype=np.int32))
                rows.append(np.full(len(cd), k))
                cols.append(gd)
                vals.append(phi[i])
        loc = (
            np.concatenate(rows).astype(np.int64) if rows else np.zeros(0, np.int64),
            np.concatenate(cols).astype(np.int64) if cols else np.zeros(0, np.int64),
            np.concatenate(vals) if vals else np.zeros(0),
        )
        allr, allc, allv = (np.concatenate(comm.allgather(a)) for a in loc)
        keep = np.abs(allv) > 1e-14  # basis values at nodes: round-off zeros dropped
        allr, allc, allv = allr[keep], allc[keep], allv[keep]
        self.dofs, col = np.unique(allc, return_inverse=True)
        self.dofs.setflags(write=False)
        self.N = sp.csr_matrix((allv, (allr, col)), shape=(n, self.dofs.size))
        # owned part of the gathered dof list (for the gathers)
        r0, r1 = V.dofmap.index_map.local_range
        self._own_pos = np.flatnonzero((self.dofs >= r0) & (self.dofs < r1))
        self._own_local = (self.dofs[self._own_pos] - r0).astype(np.int64)
        _log.debug("PointEvaluator: %d points, %d dofs", n, self.dofs.size)

    @classmethod
    def at_boundary(cls, solid, name: str) -> PointEvaluator:
        """Evaluator at the dof coordinates of boundary ``name`` (N is then a 0/1 selection
        of those dofs, plus neighbours with zero weight dropped)."""
        _, x = solid.boundary_dofs(name)
        return cls(solid, x)

    @property
    def n_points(self) -> int:
        return self.N.shape[0]

    def _gather(self, func) -> np.ndarray:
        bs = self.solid.bs
        arr = func.x.array.reshape(-1, bs)
        out = np.zeros((self.dofs.size, bs))
        out[self._own_pos] = arr[self._own_local]
        res = np.empty_like(out)
        self.solid.comm.Allreduce(out, res, op=MPI.SUM)
        return res

    def displacement(self) -> np.ndarray:
        """(n_nodes_used, gdim) displacement at ``dofs`` (m), on every rank."""
        return self._gather(self.solid.u)

    def velocity(self) -> np.ndarray:
        """(n_nodes_used, gdim) velocity at ``dofs`` (m/s), on every rank."""
        return self._gather(self.solid.v)

    def acceleration(self) -> np.ndarray:
        """(n_nodes_used, gdim) acceleration at ``dofs`` (m/s²), on every rank."""
        return self._gather(self.solid.a)

    def point_displacement(self) -> np.ndarray:
        """(n_points, gdim) N u (m)."""
        return self.N @ self.displacement()

    def point_velocity(self) -> np.ndarray:
        """(n_points, gdim) N v (m/s)."""
        return self.N @ self.velocity()

    def point_acceleration(self) -> np.ndarray:
        """(n_points, gdim) N a (m/s²)."""
        return self.N @ self.acceleration()

    def nodal_forces(self, point_forces: np.ndarray) -> np.ndarray:
        """Nᵀ F: (n_nodes_used, gdim) nodal forces (N) from (n_points, gdim) point forces."""
        F = np.asarray(point_forces, dtype=float)
        if F.shape != (self.n_points, self.solid.gdim):
            raise ValueError(
                f"point_forces must have shape ({self.n_points}, {self.solid.gdim}), "
                f"got {F.shape}"
            )
        return self.N.T @ F

    def apply_point_forces(self, point_forces: np.ndarray) -> None:
        """Set the solid's nodal forces to Nᵀ F (replacing earlier ones)."""
        self.solid.set_nodal_forces(self.dofs, self.nodal_forces(point_forces))
