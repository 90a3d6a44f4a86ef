"""Natural frequencies of a solid: K φ = ω² M φ (consistent mass, tangent at u), by SLEPc.

Shift-and-invert about 0 with the Dirichlet rows of M zeroed (their eigenvalues go to
infinity, out of the way).
"""

from __future__ import annotations

import math

import dolfinx.fem.petsc
import numpy as np
import ufl
from dolfinx import fem

__all__ = ["eigenfrequencies", "eigenmodes"]


def eigenfrequencies(solid, n: int = 3) -> np.ndarray:
    """The n lowest natural frequencies f = ω/(2π) (Hz), ascending."""
    return eigenmodes(solid, n)[0]


def eigenmodes(solid, n: int = 3) -> tuple[np.ndarray, list[np.ndarray]]:
    """(frequencies (Hz), mode shapes) of the n lowest modes; each shape is an array
    shaped like ``solid.u.x.array`` (ghosts updated), M-normalised."""
    if not (isinstance(n, int) and n >= 1):
        raise ValueError(f"n must be a positive integer, got {n!r}")
    from slepc4py import SLEPc

    K = dolfinx.fem.petsc.assemble_matrix(solid._K, bcs=solid._bcs, diagonal=1.0)
    K.assemble()
    M = dolfinx.fem.petsc.assemble_matrix(
        fem.form(solid._rho * ufl.inner(solid.du, solid.w) * solid.dx), bcs=solid._bcs,
        diagonal=0.0)
    M.assemble()
    eps = SLEPc.EPS().create(solid.comm)
    eps.setOperators(K, M)
    eps.setProblemType(SLEPc.EPS.ProblemType.GHEP)
    eps.setDimensions(n)
    st = eps.getST()
    st.setType(SLEPc.ST.Type.SINVERT)
    st.setShift(0.0)
    ksp = st.getKSP()
    ksp.setType("preonly")
    pc = ksp.getPC()
    pc.setType("lu")
    pc.setFactorSolverType("mumps")
    eps.setWhichEigenpairs(SLEPc.EPS.Which.TARGET_MAGNITUDE)
    eps.setTarget(0.0)
    eps.setTolerances(1e-10, 200)
    eps.solve()
    nconv = eps.getConverged()
    if nconv < n:
        raise RuntimeError(f"SLEPc converged {nconv} of {n} eigenpairs")
    pairs = []
    vr = K.createVecRight()
    for i in range(nconv):
        lam = eps.getEigenpair(i, vr).real
        f = fem.Function(solid.V)
        f.x.array[: solid.n_owned] = vr.array_r
        f.x.scatter_forward()
        pairs.append((lam, f.x.array.copy()))
    pairs.sort(key=lambda p: p[0])
    K.destroy()
    M.destroy()
    eps.destroy()
    freqs = np.array([math.sqrt(max(p[0], 0.0)) / (2 * math.pi) for p in pairs[:n]])
    return freqs, [p[1] for p in pairs[:n]]
