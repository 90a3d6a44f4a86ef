"""Cases: discovery, parameter resolution and the one way every case is run.

A case lives in ``cases/<snake_name>/case.py`` and defines ``CASE = Case(...)`` (see
``docs/dev/CONTRACTS.md``). :func:`run_case` is what ``sphfsi run`` and the tests both call,
so a case behaves the same from the command line, from a script and under pytest.
"""

from __future__ import annotations

import dataclasses
import importlib
import logging
import pkgutil
import platform
import subprocess
import sys
import time
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

from coupling.params import as_dict, resolve
from coupling.rundir import RunDirectory

__all__ = ["Case", "Check", "check", "all_cases", "get_case", "run_case", "versions"]

log = logging.getLogger(__name__)


@dataclasses.dataclass(frozen=True)
class Case:
    """A benchmark case.

    Attributes:
        name: command-line name, e.g. ``"dam-break-2d"``.
        summary: one line for ``sphfsi cases``.
        parameters: the frozen parameter dataclass (fields declared with ``param``).
        run: ``run(params, out: RunDirectory) -> dict`` with keys ``n_steps``,
            ``n_fluid_particles``, ``n_wall_particles``, ``metrics``, ``checks``.
        plot: optional ``plot(run_dir: Path) -> list[Path]`` drawing PNGs vs the reference.
        smoke: overrides giving a CI-size run (seconds to a minute).
        validation: overrides giving the validation resolution of ``sphfsi validate``.
        variants: named override sets (e.g. one per coupling scheme) that ``sphfsi
            validate`` also runs, on top of ``validation``, for a comparison table.
        variant_metrics: metric names (keys of ``metrics``) shown in that table.
    """

    name: str
    summary: str
    parameters: type
    run: Callable[[Any, RunDirectory], dict]
    plot: Callable[[Path], list[Path]] | None = None
    smoke: Mapping[str, Any] = dataclasses.field(default_factory=dict)
    validation: Mapping[str, Any] = dataclasses.field(default_factory=dict)
    variants: Mapping[str, Mapping[str, Any]] = dataclasses.field(default_factory=dict)
    variant_metrics: tuple[str, ...] = ()


@dataclasses.dataclass(frozen=True)
class Check:
    """A metric judged against a limit: passes when ``value <= limit`` (or ``>=``)."""

    name: str
    value: float
    limit: float
    op: str = "<="
    unit: str = "-"
    note: str = ""

    @property
    def passed(self) -> bool:
        v = float(self.value)
        if v != v:  # NaN never passes
            return False
        return v <= self.limit if self.op == "<=" else v >= self.limit

    def as_dict(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "value": float(self.value),
            "op": self.op,
            "limit": float(self.limit),
            "unit": self.unit,
            "passed": self.passed,
            "note": self.note,
        }


def check(
    name: str, value: float, limit: float, op: str = "<=", unit: str = "-", note: str = ""
) -> Check:
    """Shorthand for :class:`Check`; ``op`` is ``"<="`` or ``">="``."""
    if op not in ("<=", ">="):
        raise ValueError(f"check op must be '<=' or '>=', got {op!r}")
    return Check(name, float(value), float(limit), op, unit, note)


def _cases_root() -> Path:
    import cases

    return Path(cases.__file__).parent


def all_cases() -> dict[str, Case]:
    """Every case found in ``cases/*/case.py``, by name (sorted)."""
    import cases

    found: dict[str, Case] = {}
    for mod in pkgutil.iter_modules(cases.__path__):
        if not mod.ispkg or mod.name.startswith("_"):
            continue
        if not (_cases_root() / mod.name / "case.py").exists():
            continue
        m = importlib.import_module(f"cases.{mod.name}.case")
        c = getattr(m, "CASE", None)
        if isinstance(c, Case):
            found[c.name] = c
    return dict(sorted(found.items()))


def get_case(name: str) -> Case:
    """The case called ``name``; a ValueError lists the known cases otherwise."""
    known = all_cases()
    if name not in known:
        alt = name.replace("_", "-")
        if alt in known:
            return known[alt]
        raise ValueError(f"unknown case '{name}'; known cases: {', '.join(known) or '(none)'}")
    return known[name]


def _git_hash() -> str | None:
    try:
        out = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"],
            cwd=Path(__file__).parent,
            capture_output=True,
            text=True,
            timeout=5,
        )
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout.strip() or None if out.returncode == 0 else None


def versions() -> dict[str, str | None]:
    """Versions of Python and the libraries a run depends on."""
    v: dict[str, str | None] = {"python": platform.python_version()}
    for mod in ("numpy", "numba", "scipy", "h5py", "mpi4py", "dolfinx", "petsc4py", "gmsh"):
        try:
            m = importlib.import_module(mod)
            v[mod] = str(getattr(m, "__version__", None))
        except Exception:  # noqa: BLE001 - a missing optional library is just "None"
            v[mod] = None
    try:
        from importlib.metadata import version

        v["sphfsi"] = version("sphfsi")
    except Exception:  # noqa: BLE001
        v["sphfsi"] = None
    v["git"] = _git_hash()
    return v


def _mpi_size() -> int:
    try:
        from mpi4py import MPI
    except ImportError:  # pragma: no cover
        return 1
    return MPI.COMM_WORLD.size


def run_case(
    name: str,
    overrides: Mapping[str, Any] | None = None,
    out_dir: str | Path | None = None,
    *,
    smoke: bool = False,
    validation: bool = False,
    progress: bool = True,
    plot: bool = True,
) -> dict[str, Any]:
    """Resolve parameters, run the case into ``out_dir`` and write config/summary/plots.

    Parameter precedence: defaults < ``smoke``/``validation`` presets < ``overrides``.
    All parameter errors are raised before any work is done.

    Returns:
        The summary dict (also written to ``summary.json``).
    """
    case = get_case(name)
    merged: dict[str, Any] = {}
    if smoke:
        merged.update(case.smoke)
    if validation:
        merged.update(case.validation)
    merged.update(overrides or {})
    params = resolve(case.parameters, merged)
    if out_dir is None:
        out_dir = Path("runs") / case.name
    out = RunDirectory(out_dir, progress=progress)
    config = {
        "case": case.name,
        "parameters": as_dict(params),
        "overrides": {k: str(v) for k, v in (overrides or {}).items()},
        "preset": "smoke" if smoke else ("validation" if validation else "default"),
        "versions": versions(),
        "mpi_ranks": _mpi_size(),
        "command": sys.argv,
        "started": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
    }
    out.write_json("config.json", config)
    log.info("case %s -> %s", case.name, out.path)
    t0 = time.perf_counter()
    try:
        result = case.run(params, out) or {}
    finally:
        out.close()
    wall = time.perf_counter() - t0
    n_steps = int(result.get("n_steps", 0))
    n_part = int(result.get("n_fluid_particles", 0)) + int(result.get("n_wall_particles", 0))
    checks = [c.as_dict() if isinstance(c, Check) else dict(c) for c in result.get("checks", [])]
    summary = {
        "case": case.name,
        "wall_time_s": wall,
        "n_steps": n_steps,
        "n_fluid_particles": int(result.get("n_fluid_particles", 0)),
        "n_wall_particles": int(result.get("n_wall_particles", 0)),
        "particle_steps_per_s": (n_part * n_steps / wall) if wall > 0 else 0.0,
        **{
            k: v
            for k, v in result.items()
            if k not in ("checks", "n_steps", "n_fluid_particles", "n_wall_particles")
        },
        "checks": checks,
        "all_checks_passed": all(c["passed"] for c in checks),
        "parameters": as_dict(params),
    }
    out.write_json("summary.json", summary)
    if plot and case.plot is not None and out.is_root:
        try:
            summary["plots"] = [str(p) for p in case.plot(out.path)]
        except Exception as e:  # noqa: BLE001 - a failed plot must not lose the run's data
            log.warning("plotting %s failed: %s", case.name, e)
            summary["plots"] = []
        out.write_json("summary.json", summary)
    summary["run_dir"] = str(out.path)
    return summary
