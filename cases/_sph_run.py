"""The time loop shared by the fluid-only cases: step, probe, write particles, report."""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np


def run_probed(
    sim,
    out,
    *,
    t_end: float,
    probe_every: float,
    probe: Callable[[object], Sequence[float]],
    columns: Sequence[str],
    output_every: float = 0.0,
) -> np.ndarray:
    """Advance ``sim`` to ``t_end`` (s) with adaptive dt, landing on ``t_end`` exactly.

    Every ``probe_every`` s of simulated time, ``probe(sim)`` gives the values of
    ``columns[1:]`` (``columns[0]`` is the time), written as one row of the run's
    ``timeseries.csv`` (flushed); particles go to ``particles.h5/.xdmf`` every
    ``output_every`` s when that is > 0.

    Returns:
        The rows, shape (n_rows, len(columns)).
    """
    from sphfsi.io import ParticleWriter

    ts = out.timeseries(list(columns))
    prog = out.progress(t_end)
    writer = (ParticleWriter(out.file("particles"), every=output_every, enabled=out.is_root)
              if output_every > 0 else None)
    rows = []
    t_next = 0.0
    try:
        while True:
            if sim.t >= t_next - 1e-12:
                row = (sim.t, *probe(sim))
                ts.write(*row)
                rows.append(row)
                t_next += probe_every
            if writer is not None:
                writer.maybe_write(sim)
            if sim.t >= t_end - 1e-12:
                break
            dt = sim.step(min(sim.stable_dt(), t_end - sim.t))
            prog.update(sim.t, dt, sim.n_steps)
    finally:
        prog.close()
        if writer is not None:
            writer.close()
    return np.array(rows)


def read_run(out_dir):
    """(pyplot, resolved parameters, timeseries record array) of a finished run directory:
    what every case's ``plot`` starts from."""
    import json

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    params = json.loads((out_dir / "config.json").read_text())["parameters"]
    ts = np.genfromtxt(out_dir / "timeseries.csv", delimiter=",", names=True)
    return plt, params, ts
