#!/usr/bin/env bash
# Run the whole test suite (serial and `mpirun -n 2` tests), setting up what it needs first.
# Extra arguments go to pytest, e.g. `./scripts/test.sh -m "not slow" -x`.
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bash "$here/scripts/bootstrap.sh"
venv="${SPHFSI_VENV:-$here/.venv}"
export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1
# 2 cores: the MPI tests use 2 ranks x 1 thread; serial tests may use both threads.
export NUMBA_NUM_THREADS="${NUMBA_NUM_THREADS:-2}" OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1
export MPLBACKEND=Agg
cd "$here"
exec "$venv/bin/python" -m pytest tests "$@"
