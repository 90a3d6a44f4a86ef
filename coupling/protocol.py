"""The participant protocol: what a solver must offer to be coupled (preCICE-shaped).

A *participant* is one solver (the SPH fluid, the dolfinx solid, or a fake with an
analytical response in the tests) seen through a thin adapter. The coupling scheme is the
only caller; it drives both participants window by window, through these calls only. The
shape follows preCICE's ``Participant`` (initialize, max time step, write/read named data
at a relative time, advance, checkpoints), seen from the coupling's side: the scheme writes
a participant's *inputs* and reads its *outputs*.

Interface data are named NumPy arrays of shape ``(n, dim)``, dtype float64, SI units:

============== ======== ============================== ============================
name           unit     fluid (n = wall points)        solid (n = interface nodes)
============== ======== ============================== ============================
Displacement   m        input  (wall motion N u_Γ)     output
Velocity       m/s      input                          output
Acceleration   m/s²     input                          output
Force          N        output (force on wall points)  input  (nodal loads Nᵀ F)
============== ======== ============================== ============================

Time inside a step. Kinematic inputs (Displacement, Velocity, Acceleration) written
before ``advance(dt)`` are the values at the *end* of that step; the participant
interpolates linearly in time from the value it held at the step start (the end value of
its previous step, or its initial value) to the written one. Load inputs (Force) are
constant over the step: they are the step's time average. Outputs are read after a step:
kinematic outputs at ``relative_time`` τ ∈ [0, 1] of the last step (0: its start, 1: its
end, linear in between); the Force output is the time average over the last step for any
τ. The scheme interpolates the wall motion across the fluid's substeps and averages the
fluid's force over them, so a participant's ``advance`` may be a single solver step.

Call sequence (one run, per participant; ``[...]`` only in implicit schemes)::

    initialize()
        pre:  built in its initial state, consistent with the initial interface state
              (the fluid's wall points at X + N u_Γ(0), its held inputs = that motion)
        post: read_data(name, τ) returns the initial value of every output
    ┌─ per coupling window [t, t + Δt] ─────────────────────────────────────────────┐
    │ [s = save_state()]        at the window start; post: s is an immutable copy   │
    │ ┌─ per iteration ─────────────────────────────────────────────────────────┐   │
    │ │ [restore_state(s)]      iterations ≥ 2 only; post: state equals s       │   │
    │ │ ┌─ per substep i = 1..k (Σ h_i = Δt) ───────────────────────────────┐   │   │
    │ │ │ h = max_time_step()   post: h > 0 (math.inf: unlimited); no effect │   │   │
    │ │ │ write_data(name, v)   every input; pre: v.shape == (n, dim)        │   │   │
    │ │ │ advance(h_i)          pre: 0 < h_i ≤ h; post: time += h_i          │   │   │
    │ │ │ read_data(FORCE, 1)   fluid only: the step-average force           │   │   │
    │ │ └────────────────────────────────────────────────────────────────────┘   │   │
    │ │ read_data(name, 1)      solid only: its motion at the window end        │   │
    │ └──────────────────────────────────────────────────────────────────────────┘   │
    └────────────────────────────────────────────────────────────────────────────────┘

The fluid runs before the solid in ``explicit`` and ``serial-implicit`` windows;
``parallel-implicit`` runs both from the same iterate. A participant never sees a
``restore_state`` after the accepted iteration of a window, so whatever state it holds
after the last ``advance`` of a window is the accepted one (probes may read it then).

``save_state()`` returns a snapshot that owns copies of everything that ``advance``
changes (arrays, time, step counters, the held input values): mutating the participant
afterwards must not change the snapshot, and ``restore_state`` copies back, so restoring
the same snapshot twice gives the same state twice. :class:`Snapshot` does this for plain
arrays and scalars; an adapter may return any object it can restore from.

References:
    Chourdakis et al. (2022), preCICE v2: A sustainable and user-friendly coupling
    library, Open Research Europe 2:51, doi:10.12688/openreseurope.14445.2.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Mapping
from typing import Any, Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "DISPLACEMENT",
    "VELOCITY",
    "ACCELERATION",
    "FORCE",
    "KINEMATIC_DATA",
    "LOAD_DATA",
    "Participant",
    "Snapshot",
    "as_interface_array",
    "check_relative_time",
    "check_participant",
]

DISPLACEMENT = "Displacement"
VELOCITY = "Velocity"
ACCELERATION = "Acceleration"
FORCE = "Force"
#: Data interpolated linearly in time inside a step (values at the step end are written).
KINEMATIC_DATA: tuple[str, ...] = (DISPLACEMENT, VELOCITY, ACCELERATION)
#: Data held constant over a step (the step's time average).
LOAD_DATA: tuple[str, ...] = (FORCE,)

_METHODS = (
    "initialize",
    "max_time_step",
    "write_data",
    "read_data",
    "advance",
    "save_state",
    "restore_state",
)


@runtime_checkable
class Participant(Protocol):
    """One coupled solver, as the coupling scheme sees it (see the module docstring)."""

    def initialize(self) -> None:
        """Prepare the solver; afterwards every output can be read."""
        ...

    def max_time_step(self) -> float:
        """Largest stable step from the current state in s (``math.inf`` if unlimited)."""
        ...

    def write_data(self, name: str, values: NDArray[np.float64]) -> None:
        """Set input ``name`` (shape ``(n, dim)``) for the next :meth:`advance`."""
        ...

    def read_data(self, name: str, relative_time: float = 1.0) -> NDArray[np.float64]:
        """Output ``name`` of the last step at ``relative_time`` ∈ [0, 1] (a copy)."""
        ...

    def advance(self, dt: float) -> None:
        """Advance the solver by ``dt`` s with the inputs written since the last step."""
        ...

    def save_state(self) -> Any:
        """Return an immutable snapshot of everything :meth:`advance` changes."""
        ...

    def restore_state(self, state: Any) -> None:
        """Copy ``state`` (from :meth:`save_state`) back into the solver."""
        ...


def check_participant(obj: object, role: str) -> None:
    """Raise ``TypeError`` naming the missing protocol methods of ``obj``.

    Args:
        obj: the candidate participant.
        role: how the caller names it in the message (e.g. ``"fluid"``).
    """
    missing = [m for m in _METHODS if not callable(getattr(obj, m, None))]
    if missing:
        raise TypeError(
            f"{role} participant {type(obj).__name__} lacks protocol methods {missing}; "
            f"a Participant needs {list(_METHODS)}"
        )


class Snapshot(Mapping[str, Any]):
    """Immutable checkpoint: read-only copies of arrays plus scalars, by name.

    Arrays are copied on construction and marked read-only, so neither the participant
    nor the caller can change a snapshot after :meth:`Participant.save_state` returned it.
    Use :meth:`array` (which copies again) when restoring.

    Example:
        >>> s = Snapshot(u=np.zeros(3), t=0.5)
        >>> s["t"], s["u"].flags.writeable
        (0.5, False)
    """

    __slots__ = ("_items",)

    def __init__(self, **items: Any) -> None:
        frozen: dict[str, Any] = {}
        for key, value in items.items():
            if isinstance(value, np.ndarray):
                value = value.copy()
                value.flags.writeable = False
            elif isinstance(value, (list, dict, set, bytearray)):
                raise TypeError(
                    f"Snapshot item {key!r} is a mutable {type(value).__name__}; "
                    "pass an ndarray, a tuple or a scalar"
                )
            frozen[key] = value
        object.__setattr__(self, "_items", frozen)

    def __setattr__(self, key: str, value: Any) -> None:
        raise AttributeError("Snapshot is immutable")

    def __getitem__(self, key: str) -> Any:
        return self._items[key]

    def __iter__(self) -> Iterator[str]:
        return iter(self._items)

    def __len__(self) -> int:
        return len(self._items)

    def array(self, key: str) -> NDArray[np.float64]:
        """Return a writable copy of the array stored under ``key``."""
        return np.array(self._items[key], copy=True)

    def __repr__(self) -> str:
        return f"Snapshot({', '.join(self._items)})"


def as_interface_array(
    values: ArrayLike, name: str, *, n: int | None = None, dim: int | None = None
) -> NDArray[np.float64]:
    """Check interface data and return it as a C-contiguous float64 ``(n, dim)`` array.

    Args:
        values: the data.
        name: the data name, for the error message.
        n: required number of rows (points or nodes), or ``None`` for any.
        dim: required number of columns (spatial dimension), or ``None`` for any.

    Raises:
        ValueError: wrong rank or shape, or non-finite values.
    """
    arr = np.ascontiguousarray(values, dtype=np.float64)
    if arr.ndim != 2:
        raise ValueError(f"{name}: expected an (n, dim) array, got shape {arr.shape}")
    if (n is not None and arr.shape[0] != n) or (dim is not None and arr.shape[1] != dim):
        raise ValueError(
            f"{name}: expected shape ({n if n is not None else 'n'}, "
            f"{dim if dim is not None else 'dim'}), got {arr.shape}"
        )
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name}: {int(np.sum(~np.isfinite(arr)))} non-finite values")
    return arr


def check_relative_time(relative_time: float) -> float:
    """Return ``relative_time`` as float, or raise ``ValueError`` outside [0, 1]."""
    tau = float(relative_time)
    if not (0.0 <= tau <= 1.0) or math.isnan(tau):
        raise ValueError(f"relative_time must lie in [0, 1], got {relative_time!r}")
    return tau
