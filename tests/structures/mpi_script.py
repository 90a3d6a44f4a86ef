"""Run by test_solid_mpi.py serially and under ``mpirun -n 2``; prints one JSON line (rank 0).

Turek-Hron beam (coarse), SVK, gravity 2 m/s², plus a point load through Nᵀ F at point A:
explicit steps and generalised-α steps; reports the tip displacement, N's content (as a
dof-independent fingerprint) and the energies.
"""

import json
import sys

import numpy as np
from mpi4py import MPI

import structures as S
from structures import meshes


def main(h: float) -> None:
    sm = meshes.turek_hron_beam(h=h)
    mat = S.StVenantKirchhoff(1000.0, 1.4e6, 0.4)
    out = {}
    A = np.array([[0.6, 0.2]])
    pts = np.array([[0.6, 0.2], [0.45, 0.205], [0.3, 0.19]])
    for name, integ, dt, n in (("explicit", S.CentralDifference(), None, 200),
                               ("implicit", S.GeneralizedAlpha(rho_inf=0.9), 0.005, 10)):
        s = S.Solid(sm, mat, degree=2, integrator=integ, bcs=[S.Clamped("attached")],
                    gravity=[0.0, -2.0])
        ev = S.PointEvaluator(s, pts)
        ev.apply_point_forces(np.array([[0.0, 0.0], [0.0, -0.5], [0.1, 0.0]]))
        tip = S.PointEvaluator(s, A)
        step = dt if dt is not None else s.stable_dt()
        for _ in range(n):
            s.advance(step)
        e = s.energies()
        out[name] = {
            "tip": tip.point_displacement()[0].tolist(),
            "tip_v": tip.point_velocity()[0].tolist(),
            "points": ev.point_displacement().tolist(),
            "N_row_sums": np.asarray(ev.N.sum(axis=1)).ravel().tolist(),
            "n_dofs_used": int(ev.dofs.size),
            "energies": e,
            "t": s.t,
            "dt": step,
        }
    if MPI.COMM_WORLD.rank == 0:
        print("RESULT " + json.dumps(out))


if __name__ == "__main__":
    main(float(sys.argv[1]) if len(sys.argv) > 1 else 0.01)
