#!/usr/bin/env bash
# The main job: set up, then run the validated FSI case at its default size and plot it
# against the experiment. Extra arguments go to `sphfsi run`, e.g. `--set dx=0.002`.
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bash "$here/scripts/bootstrap.sh"
venv="${SPHFSI_VENV:-$here/.venv}"
export NUMBA_NUM_THREADS="${NUMBA_NUM_THREADS:-$(nproc)}" MPLBACKEND=Agg
cd "$here"
case="${SPHFSI_MAIN_CASE:-elastic-gate}"
exec "$venv/bin/sphfsi" run "$case" --out "runs/$case" "$@"
