"""Benchmark of the sphfsi SPH engine; writes JSON to bench/results/.

Measures, for 1 and 2 numba threads:

- scaling: a 2D dam-break column (1 m x 2 m in a 4 m x 3 m tank) at dx giving N = 25k,
  100k, 400k fluid particles, a fixed number of full steps (δ-SPH, artificial viscosity,
  Adami walls, adaptive dt): wall time per step, particle-steps/s, neighbour interactions/s
  and the time split (neighbour search / interactions / integration / output);
- the yardstick: DualSPHysics' 2D dam-break validation case (same geometry, dx = 0.01 m,
  20,000 fluid particles) run to 0.15 s of simulated time through the ``dam-break-2d`` case
  builder; DualSPHysics' CPU build takes 41 s for it with 2 threads on the project's machine.

Usage::

    python bench/bench_sph.py                 # everything (minutes)
    python bench/bench_sph.py --quick         # 25k only, 10 steps, yardstick to 0.02 s
    python bench/bench_sph.py --sizes 25000 --threads 1 --no-yardstick

The machine is shared: the JSON records the load average before and after each measurement
and the process CPU time next to the wall time (with 1 thread, CPU time is what the run would
take on an idle core).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import numba  # noqa: E402
import numpy as np  # noqa: E402

import sphfsi  # noqa: E402
from sphfsi.io import ParticleWriter  # noqa: E402


def _load() -> list[float]:
    try:
        return [round(v, 2) for v in os.getloadavg()]
    except OSError:
        return []


def _dam_break(dx: float, c0: float | None = None):
    from cases.dam_break_2d.case import Parameters, build
    from coupling.params import resolve

    over = {"a": 1.0, "n2": 2.0, "tank_length": 4.0, "tank_height": 3.0, "dx": dx}
    if c0 is not None:
        over["c0"] = c0
    p = resolve(Parameters, over)
    return build(p), p


def bench_steps(n_fluid: int, threads: int, steps: int) -> dict:
    """Per-step cost of the full step at about n_fluid particles."""
    numba.set_num_threads(threads)
    dx = math.sqrt(2.0 / n_fluid)
    sim, _ = _dam_break(dx)
    sim.step()  # compile / warm caches
    for _ in range(3):
        sim.step()
    for k in sim.timers:
        sim.timers[k] = 0.0
    load0 = _load()
    c0 = time.process_time()
    t0 = time.perf_counter()
    t_sim0 = sim.t
    for _ in range(steps):
        sim.step()
    wall = time.perf_counter() - t0
    cpu = time.process_time() - c0
    n_int = sim.count_interactions()
    n_part = sim.n_fluid + sim.n_wall
    with tempfile.TemporaryDirectory() as tmp:
        t1 = time.perf_counter()
        with ParticleWriter(Path(tmp) / "p") as w:
            w.write(sim)
        t_out = time.perf_counter() - t1
    split = {k: v / steps for k, v in sim.timers.items()}
    split["output_per_write"] = t_out
    return {
        "n_fluid": sim.n_fluid,
        "n_wall": sim.n_wall,
        "dx_m": dx,
        "threads": threads,
        "steps": steps,
        "wall_time_s": wall,
        "cpu_time_s": cpu,
        "simulated_time_s": sim.t - t_sim0,
        "time_per_step_s": wall / steps,
        "particle_steps_per_s": n_part * steps / wall,
        "interactions_per_step": n_int,
        "neighbour_interactions_per_s": n_int * steps / wall,
        "time_split_per_step_s": split,
        "loadavg_before": load0,
        "loadavg_after": _load(),
    }


def bench_yardstick(threads: int, t_end: float, c0: float | None = None) -> dict:
    """DualSPHysics' 2D dam break (dx = 0.01 m) to t_end with adaptive dt."""
    numba.set_num_threads(threads)
    sim, p = _dam_break(0.01, c0)
    sim.step(1e-12)  # compile outside the timing (DualSPHysics is compiled ahead of time)
    sim.restore_state(_fresh_state(p, c0))
    load0 = _load()
    c0 = time.process_time()
    t0 = time.perf_counter()
    while sim.t < t_end - 1e-12:
        sim.step(min(sim.stable_dt(), t_end - sim.t))
    wall = time.perf_counter() - t0
    cpu = time.process_time() - c0
    n_part = sim.n_fluid + sim.n_wall
    return {
        "case": "DualSPHysics 2D dam break: 1 m x 2 m column, 4 m x 3 m tank, dx = 0.01 m",
        "threads": threads,
        "n_fluid": sim.n_fluid,
        "n_wall": sim.n_wall,
        "c0_m_s": sim.config.c0,
        "h_m": sim.h,
        "simulated_time_s": sim.t,
        "steps": sim.n_steps,
        "wall_time_s": wall,
        "cpu_time_s": cpu,
        "particle_steps_per_s": n_part * sim.n_steps / wall,
        "dualsphysics_wall_time_s_2_threads": 41.0,
        "within_yardstick": (wall <= 41.0 * t_end / 0.15) if threads == 2 else None,
        "time_split_s": dict(sim.timers),
        "loadavg_before": load0,
        "loadavg_after": _load(),
    }


def parallel_probe(threads: list[int]) -> dict:
    """Wall time of a trivially parallel numba loop per thread count: on a shared machine it
    tells how many cores were really free during the benchmark."""
    from numba import njit, prange

    @njit(parallel=True)
    def work(a):
        s = np.zeros(a.shape[0])
        for i in prange(a.shape[0]):
            x = 0.0
            for k in range(2000):
                x += math.sin(a[i] + k)
            s[i] = x
        return s

    a = np.random.default_rng(0).random(20000)
    work(a)
    out = {}
    for t in threads:
        numba.set_num_threads(t)
        t0 = time.perf_counter()
        work(a)
        out[str(t)] = time.perf_counter() - t0
    return {"wall_time_s_by_threads": out, "loadavg": _load()}


def _fresh_state(p, c0):
    from cases.dam_break_2d.case import build

    return build(p).save_state()


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--sizes", type=int, nargs="*", default=[25_000, 100_000, 400_000])
    ap.add_argument("--threads", type=int, nargs="*", default=[1, 2])
    ap.add_argument("--steps", type=int, default=None, help="steps per size (default by N)")
    ap.add_argument("--t-end", type=float, default=0.15, help="yardstick simulated time (s)")
    ap.add_argument("--no-yardstick", action="store_true")
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--out", type=Path, default=ROOT / "bench" / "results")
    ap.add_argument("--tag", default=None, help="output name bench_sph_<tag>.json")
    a = ap.parse_args(argv)
    if a.quick:
        a.sizes, a.t_end = [25_000], 0.02
        a.steps = a.steps or 10
    threads = [t for t in a.threads if t <= numba.config.NUMBA_NUM_THREADS]
    res: dict = {
        "bench": "bench_sph",
        "date": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        "machine": {"platform": platform.platform(), "cpus": os.cpu_count(),
                    "numba_max_threads": numba.config.NUMBA_NUM_THREADS},
        "versions": {"numpy": np.__version__, "numba": numba.__version__,
                     "sphfsi": sphfsi.__version__},
        "scaling": [],
        "yardstick": [],
    }
    res["parallel_probe_before"] = parallel_probe(threads)
    for n in a.sizes:
        steps = a.steps or max(5, int(2_000_000 / n))
        for t in threads:
            r = bench_steps(n, t, steps)
            print(json.dumps({k: r[k] for k in ("n_fluid", "threads", "time_per_step_s",
                                                "particle_steps_per_s")}), flush=True)
            res["scaling"].append(r)
    if not a.no_yardstick:
        for t in sorted(threads, reverse=True):
            r = bench_yardstick(t, a.t_end)
            print(json.dumps({k: r[k] for k in ("threads", "steps", "wall_time_s",
                                                "within_yardstick")}), flush=True)
            res["yardstick"].append(r)
    res["parallel_probe_after"] = parallel_probe(threads)
    a.out.mkdir(parents=True, exist_ok=True)
    tag = a.tag or ("quick" if a.quick else "full")
    path = a.out / f"bench_sph_{tag}.json"
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(res, indent=2) + "\n")
    os.replace(tmp, path)
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
