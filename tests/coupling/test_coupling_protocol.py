"""Protocol, snapshots and the call sequence the schemes follow (checkpoint timing)."""

import math

import numpy as np
import pytest
from coupling_fakes import AddedMassFluid, LinearSolid, TwoOscillator

from coupling.driver import CoupledSimulation
from coupling.protocol import (
    Participant,
    Snapshot,
    as_interface_array,
    check_participant,
    check_relative_time,
)
from coupling.schemes import coupling_scheme


def test_fakes_satisfy_the_protocol():
    fluid, solid, _ = TwoOscillator().build()
    assert isinstance(fluid, Participant) and isinstance(solid, Participant)
    check_participant(fluid, "fluid")


def test_check_participant_names_missing_methods():
    class Half:
        def initialize(self):
            pass

        def advance(self, dt):
            pass

    with pytest.raises(TypeError, match=r"save_state.*restore_state|restore_state"):
        check_participant(Half(), "fluid")
    assert not isinstance(Half(), Participant)


def test_snapshot_copies_and_is_read_only():
    u = np.arange(6.0).reshape(3, 2)
    s = Snapshot(u=u, t=1.5)
    u[0, 0] = 99.0  # mutate the source after saving
    assert s["u"][0, 0] == 0.0
    with pytest.raises(ValueError):
        s["u"][0, 0] = 5.0  # read-only view
    with pytest.raises(AttributeError):
        s.t = 2.0
    restored = s.array("u")
    restored[1, 1] = -1.0  # a restored copy does not alias the snapshot
    assert s["u"][1, 1] == 3.0
    assert set(s) == {"u", "t"} and len(s) == 2
    with pytest.raises(TypeError, match="mutable list"):
        Snapshot(x=[1, 2])


@pytest.mark.parametrize("make", ["solid", "fluid"])
def test_checkpoint_immutability_of_participants(make):
    """save → mutate the participant (advance, in-place writes) → restore → identical."""
    fluid, solid, _ = TwoOscillator().build()
    p = solid if make == "solid" else fluid
    p.initialize()
    if make == "solid":
        p.write_data("Force", np.array([[0.3]]))
    else:
        p.write_data("Displacement", np.array([[0.05]]))
    p.advance(0.01)
    state = ("u", "v", "a", "f", "t", "steps") if make == "solid" else ("F", "t", "steps")
    before = {k: np.array(getattr(p, k), copy=True) for k in state}
    wall_before = {k: v.copy() for k, v in getattr(p, "wall", {}).items()}
    snap = p.save_state()
    # mutate: another step, and in-place changes of every array the participant holds
    if make == "solid":
        p.write_data("Force", np.array([[7.0]]))
    else:
        p.write_data("Acceleration", np.array([[3.0]]))
    p.advance(0.02)
    for k in state:
        v = getattr(p, k)
        if isinstance(v, np.ndarray):
            v += 123.0
    if make == "fluid":
        for v in p.wall.values():
            v += 5.0
    for v in snap.values():  # the snapshot itself did not change
        if isinstance(v, np.ndarray):
            assert not v.flags.writeable
    p.restore_state(snap)
    for k, v in before.items():
        np.testing.assert_array_equal(getattr(p, k), v, err_msg=k)
    for k, v in wall_before.items():
        np.testing.assert_array_equal(p.wall[k], v, err_msg=k)
    # restoring twice gives the same state twice (the restore copied)
    p.advance(0.01)
    out1 = p.read_data("Force" if make == "fluid" else "Displacement")
    p.restore_state(snap)
    p.advance(0.01)
    np.testing.assert_array_equal(out1, p.read_data("Force" if make == "fluid" else "Displacement"))


def test_as_interface_array_checks_shape_and_finiteness():
    assert as_interface_array([[1, 2]], "Force", n=1, dim=2).dtype == np.float64
    with pytest.raises(ValueError, match=r"\(n, dim\)"):
        as_interface_array([1.0, 2.0], "Force")
    with pytest.raises(ValueError, match=r"expected shape \(3, 2\)"):
        as_interface_array(np.zeros((2, 2)), "Force", n=3, dim=2)
    with pytest.raises(ValueError, match="non-finite"):
        as_interface_array([[math.nan, 0.0]], "Force")


@pytest.mark.parametrize("tau", [-0.1, 1.5, math.nan])
def test_relative_time_outside_unit_interval_is_rejected(tau):
    with pytest.raises(ValueError, match=r"\[0, 1\]"):
        check_relative_time(tau)


def _window_calls(calls):
    """Split a recorded call log into windows at each solid 'read_data' burst end."""
    return [c for c in calls if c[1] in ("save_state", "restore_state", "advance")]


def test_explicit_sequence_has_no_checkpoints_and_fluid_goes_first():
    calls = []
    fluid, solid, mapping = TwoOscillator().build(calls=calls)
    sim = CoupledSimulation(fluid, solid, mapping, coupling_scheme("explicit", window=0.1))
    sim.run(0.3)
    assert calls[:2] == [("fluid", "initialize"), ("solid", "initialize")]
    seq = _window_calls(calls)
    assert seq == [("fluid", "advance"), ("solid", "advance")] * 3
    # inputs are written before each advance, outputs read after it
    i_adv = calls.index(("fluid", "advance"))
    assert calls[i_adv - 1] == ("fluid", "write_data")
    assert ("fluid", "read_data") in calls[i_adv + 1 : i_adv + 2]


def test_serial_implicit_checkpoint_sequence():
    """Per window: save both once, before any advance; restore both before every
    iteration after the first; never restore after the accepted iteration."""
    calls = []
    fluid, solid, mapping = TwoOscillator().build(calls=calls)
    scheme = coupling_scheme(
        "serial-implicit",
        acceleration="constant",
        acceleration_options={"omega": 0.5},
        convergence="absolute",
        convergence_limit=1e-10,
        window=0.05,
    )
    sim = CoupledSimulation(fluid, solid, mapping, scheme)
    sim.run(0.15)
    seq = _window_calls(calls)
    expected = []
    for r in sim.windows:
        assert r.iterations >= 3  # constant ω = 0.5 needs several iterations here
        expected += [("fluid", "save_state"), ("solid", "save_state")]
        for k in range(r.iterations):
            if k > 0:
                expected += [("fluid", "restore_state"), ("solid", "restore_state")]
            expected += [("fluid", "advance"), ("solid", "advance")]
    assert seq == expected
    # the participants' clocks end on the windows (no iteration leaked time)
    assert fluid.t == pytest.approx(0.15, abs=1e-14)
    assert solid.t == pytest.approx(0.15, abs=1e-14)
    assert solid.steps == 3 and fluid.steps == 3


def test_parallel_implicit_checkpoint_sequence():
    calls = []
    fluid, solid, mapping = TwoOscillator().build(calls=calls)
    scheme = coupling_scheme(
        "parallel-implicit",
        acceleration="iqn-ils",
        window=0.05,
        convergence="absolute",
        convergence_limit=1e-10,
    )
    sim = CoupledSimulation(fluid, solid, mapping, scheme)
    sim.run(0.1)
    seq = _window_calls(calls)
    n_restore = sum(1 for c in seq if c[1] == "restore_state")
    assert n_restore == 2 * sum(r.iterations - 1 for r in sim.windows)
    assert sum(1 for c in seq if c[1] == "save_state") == 2 * len(sim.windows)
    assert seq[-1][1] == "advance"


def test_restore_returns_exact_window_start_state():
    """After a window with several iterations the solid equals a fresh single step with
    the accepted force (the rejected iterations left no trace)."""
    prob = TwoOscillator()
    fluid, solid, mapping = prob.build()
    scheme = coupling_scheme(
        "serial-implicit",
        acceleration="aitken",
        window=0.05,
        convergence="absolute",
        convergence_limit=1e-12,
    )
    sim = CoupledSimulation(fluid, solid, mapping, scheme)
    sim.run(0.05)
    assert sim.windows[0].iterations > 2
    ref = LinearSolid(solid.M, solid.K, [[prob.u0]], a0=[[-(prob.omega**2) * prob.u0]])
    ref.write_data("Force", solid.forces_seen[-1])
    ref.advance(0.05)
    np.testing.assert_array_equal(ref.u, solid.u)
    assert isinstance(fluid, AddedMassFluid)
