"""Coupling logs (CSV columns, flushing, cumulative energy, summary) and the run driver."""

import csv
import json
import math

import numpy as np
import pytest
from coupling_fakes import AddedMassFluid, LinearSolid, PrescribedLoadFluid, TwoOscillator

from coupling.driver import CoupledSimulation
from coupling.logs import ENERGY_COLUMNS, ITERATION_COLUMNS, CouplingLogs
from coupling.mapping import ConservativeMapping
from coupling.schemes import WindowResult, coupling_scheme


def _read(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def _result(window, t, its=2, work=(1.0, 1.0), converged=True):
    return WindowResult(window, t, 0.1, its, converged, 1e-9, 0.5, work[0], work[1], 1, 1)


def test_columns_flush_and_cumulative_energy(tmp_path):
    logs = CouplingLogs(tmp_path / "coupling")
    logs.record(_result(1, 0.1, its=3, work=(2.0, 1.5)))
    # flushed: readable while the files are still open
    rows = _read(tmp_path / "coupling" / "iterations.csv")
    assert (
        tuple(rows[0]) == ITERATION_COLUMNS == ("window", "t_s", "iterations", "residual", "omega")
    )
    assert rows[0]["iterations"] == "3"
    logs.record(_result(2, 0.2, its=5, work=(-1.0, -0.25), converged=False))
    logs.close()
    energy = _read(tmp_path / "coupling" / "energy.csv")
    assert (
        tuple(energy[0]) == ENERGY_COLUMNS == ("t_s", "fluid_work_J", "solid_work_J", "mismatch_J")
    )
    assert [float(r["fluid_work_J"]) for r in energy] == [2.0, 1.0]
    assert [float(r["solid_work_J"]) for r in energy] == [1.5, 1.25]
    assert [float(r["mismatch_J"]) for r in energy] == [0.5, -0.25]
    s = logs.summary()
    assert s == {
        "windows": 2,
        "iterations_total": 8,
        "iterations_mean": 4.0,
        "iterations_max": 5,
        "windows_not_converged": 1,
        "t_s": 0.2,
        "fluid_work_J": 1.0,
        "solid_work_J": 1.25,
        "mismatch_J": -0.25,
        "mismatch_max_J": 0.5,
        "mismatch_rel": 0.25 / 2.0,
    }
    json.dumps(s, allow_nan=False)  # JSON-able for summary.json


def test_memory_only_logs_and_empty_summary():
    logs = CouplingLogs(None)
    s = logs.summary()
    assert s["windows"] == 0 and s["iterations_mean"] is None
    json.dumps(s, allow_nan=False)
    logs.record(_result(1, 0.1))
    assert logs.summary()["windows"] == 1


def test_energy_bookkeeping_of_a_constant_load():
    """Constant load F0 on a spring from rest. The solid receives W_s = F0 u_solid(t); the
    fluid does W_f = F0 x_wall(t) along the wall motion it was given. Explicit: x_wall is
    the predicted motion, so mismatch = F0 (x_wall − u_solid) exactly; converged
    serial-implicit: x_wall = u_solid and the mismatch vanishes."""
    m, k, F0 = 1.0, 4.0, 2.0
    for name in ("explicit", "serial-implicit"):
        solid = LinearSolid([[m]], [[k]], [[0.0]])
        fluid = PrescribedLoadFluid(1, 1, lambda t: np.array([[F0]]))
        scheme = coupling_scheme(name, window=0.05, convergence="absolute", convergence_limit=1e-14)
        s = CoupledSimulation(fluid, solid, ConservativeMapping(np.eye(1)), scheme).run(1.0)
        u, x = solid.u[0, 0], fluid.wall["Displacement"][0, 0]
        assert s["solid_work_J"] == pytest.approx(F0 * u, rel=1e-12)
        assert s["fluid_work_J"] == pytest.approx(F0 * x, rel=1e-12)
        assert s["mismatch_J"] == pytest.approx(F0 * (x - u), rel=1e-6, abs=1e-13)
        if name == "explicit":
            assert abs(x - u) > 1e-4 * abs(u)
        else:
            assert abs(s["mismatch_J"]) < 1e-13


def test_staggering_shows_as_energy_mismatch():
    """Explicit coupling with a predicted wall motion: the fluid moves the wall along the
    prediction, the solid along its own answer, and the logs see the difference; the
    converged implicit run closes it to round-off."""
    mism = {}
    for name in ("explicit", "serial-implicit"):
        fluid, solid, mapping = TwoOscillator(ma=0.8).build()
        scheme = coupling_scheme(name, window=0.05, convergence="absolute", convergence_limit=1e-13)
        s = CoupledSimulation(fluid, solid, mapping, scheme).run(2.0)
        mism[name] = s["mismatch_max_J"]
    assert mism["explicit"] > 1e-6
    assert mism["serial-implicit"] < 1e-12


def test_driver_writes_logs_calls_back_and_lands_on_t_end(tmp_path):
    fluid, solid, mapping = TwoOscillator().build()
    scheme = coupling_scheme("serial-implicit", acceleration="iqn-ils", window=0.03)
    with CouplingLogs(tmp_path) as logs:
        sim = CoupledSimulation(fluid, solid, mapping, scheme, logs)
        seen = []
        summary = sim.run(0.1, on_window=seen.append)
    # 0.03, 0.03, then 0.04 left (< 1.5 windows): two windows of 0.02, no 0.01 sliver
    assert [r.window for r in seen] == [1, 2, 3, 4]
    assert seen[-1].t_s == pytest.approx(0.1, abs=1e-15) and sim.t == 0.1
    assert fluid.t == pytest.approx(0.1, abs=1e-15) and solid.t == pytest.approx(0.1)
    rows = _read(tmp_path / "iterations.csv")
    assert [int(r["window"]) for r in rows] == [1, 2, 3, 4]
    assert [float(r["t_s"]) for r in rows] == pytest.approx([0.03, 0.06, 0.08, 0.1])
    assert len(_read(tmp_path / "energy.csv")) == 4
    assert summary["windows"] == 4
    for key in ("wall_time_s", "time_fluid_s", "time_solid_s", "time_mapping_s", "time_scheme_s"):
        assert summary[key] >= 0.0
    # continue the same run
    summary = sim.run(0.16)
    assert summary["windows"] == 6 and sim.t == pytest.approx(0.16)


def test_driver_avoids_a_sliver_window():
    fluid, solid, mapping = TwoOscillator().build()
    sim = CoupledSimulation(fluid, solid, mapping, coupling_scheme("explicit", window=0.1))
    sim.run(0.32)  # 0.1, 0.1, then 0.12 left: two windows of 0.06, not 0.1 + 0.02
    assert [r.dt_s for r in sim.windows] == pytest.approx([0.1, 0.1, 0.06, 0.06])


def test_driver_argument_errors():
    fluid, solid, mapping = TwoOscillator().build()
    with pytest.raises(TypeError, match="CouplingScheme"):
        CoupledSimulation(fluid, solid, mapping, "explicit")
    with pytest.raises(TypeError, match="lacks protocol methods"):
        CoupledSimulation(object(), solid, mapping, coupling_scheme("explicit", window=0.1))
    sim = CoupledSimulation(fluid, solid, mapping, coupling_scheme("explicit", window=0.1))
    for bad in (0.0, -1.0, math.inf, math.nan):
        with pytest.raises(ValueError, match="t_end"):
            sim.run(bad)


def test_driver_works_with_multi_dim_data_and_nontrivial_mapping():
    """3 wall points on 2 nodes, dim = 2: the scheme maps motion with N, loads with Nᵀ."""
    N = np.array([[1.0, 0.0], [0.5, 0.5], [0.0, 1.0]])
    mapping = ConservativeMapping(N)
    solid = LinearSolid(np.eye(2), 10 * np.eye(2), np.zeros((2, 2)))
    F = np.array([[1.0, -2.0], [0.0, 4.0], [3.0, 0.0]])
    fluid = PrescribedLoadFluid(3, 2, lambda t: F)
    sim = CoupledSimulation(fluid, solid, mapping, coupling_scheme("explicit", window=0.01))
    sim.run(0.01)
    np.testing.assert_allclose(solid.forces_seen[0], N.T @ F, rtol=1e-15)
    assert isinstance(fluid, PrescribedLoadFluid) and not isinstance(fluid, AddedMassFluid)
