"""Resolution study and material sensitivity of ``elastic-gate`` -> JSON + docs/elastic_gate.md.

Runs the case at several particle spacings (the solid mesh fixed at gate_thickness/4) and
with the other (E, ν) pair in use, computes the metrics against the experiment for each,
and writes ``bench/results/study_elastic_gate.json``, ``docs/elastic_gate.md`` (tables)
and ``docs/validation_figures/elastic_gate_study.png`` (tip curves overlaid). Every
number in the Markdown comes from these runs.

Usage::

    python bench/study_elastic_gate.py [--dx 0.0025 0.002 0.001] [--t-end 0.4] [--skip-material]
"""

from __future__ import annotations

import argparse
import json
import pathlib
import shutil
import sys
import time

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[1]
RUNS = ROOT / "runs" / "study_elastic_gate"


def _run(tag: str, overrides: dict) -> dict:
    from coupling.registry import run_case

    s = run_case(
        "elastic-gate",
        {**overrides, "output_every": 0.0},
        RUNS / tag,
        progress=sys.stderr.isatty(),
        plot=False,
    )
    m = s["metrics"]
    keys = (
        "peak_dx_m",
        "peak_dx_time_s",
        "peak_dx_rel_err",
        "rms_dx_over_peak",
        "peak_dy_m",
        "rms_dy_over_peak",
    )
    return {
        "tag": tag,
        "overrides": overrides,
        "wall_time_s": s["wall_time_s"],
        "n_fluid_particles": s["n_fluid_particles"],
        "iterations_mean": m["coupling"]["iterations_mean"],
        **{k: m.get(k) for k in keys},
    }


def _from_run_dir(tag: str, run_dir: pathlib.Path) -> dict:
    """A row from a finished run directory (e.g. the one ``sphfsi validate`` left)."""
    s = json.loads((run_dir / "summary.json").read_text())
    m = s["metrics"]
    keys = ("peak_dx_m", "peak_dx_time_s", "peak_dx_rel_err", "rms_dx_over_peak",
            "peak_dy_m", "rms_dy_over_peak")
    dst = RUNS / tag
    dst.mkdir(parents=True, exist_ok=True)
    if (dst / "timeseries.csv").resolve() != (run_dir / "timeseries.csv").resolve():
        shutil.copyfile(run_dir / "timeseries.csv", dst / "timeseries.csv")
    return {"tag": tag, "overrides": {"dx": s["parameters"]["dx"]}, "wall_time_s": s["wall_time_s"],
            "n_fluid_particles": s["n_fluid_particles"],
            "iterations_mean": m["coupling"]["iterations_mean"], **{k: m.get(k) for k in keys}}


def _plot(rows: list[dict], out: pathlib.Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from cases.elastic_gate.case import _ref

    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    for ax, comp, axis in ((axes[0], "dx", "x"), (axes[1], "dy", "y")):
        for r in rows:
            ts = np.genfromtxt(RUNS / r["tag"] / "timeseries.csv", delimiter=",", names=True)
            ax.plot(ts["t_s"], ts[f"tip_{comp}_m"] * 1e3, lw=1.5, label=r["tag"])
        e = _ref(f"antoci2007_exp_gate_tip_{axis}.csv")
        ax.plot(e[:, 0], e[:, 1] * 1e3, "ko", mfc="none", label="experiment")
        ax.set_xlabel("t (s)")
        ax.set_ylabel(f"gate tip {comp} (mm)")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dx", type=float, nargs="*", default=[0.0025, 0.002, 0.001])
    ap.add_argument("--t-end", type=float, default=0.4)
    ap.add_argument("--skip-material", action="store_true")
    ap.add_argument("--add-run", nargs=2, action="append", default=[], metavar=("TAG", "DIR"),
                    help="add a finished run directory as a row (e.g. the validation run)")
    ap.add_argument("--add-material-run", nargs=2, action="append", default=[],
                    metavar=("TAG", "DIR"), help="a finished run with other material constants")
    args = ap.parse_args(argv)
    rows = [_run(f"dx={dx * 1e3:g}mm", {"dx": dx, "t_end": args.t_end}) for dx in args.dx]
    rows += [_from_run_dir(tag, pathlib.Path(d)) for tag, d in args.add_run]
    rows.sort(key=lambda r: -r["overrides"]["dx"])
    mat = [_from_run_dir(tag, pathlib.Path(d)) for tag, d in args.add_material_run]
    if not args.skip_material and not mat:
        mat = [
            _run(
                "dx=2mm E=10MPa nu=0.49", {"dx": 0.002, "t_end": args.t_end, "E": 10e6, "nu": 0.49}
            )
        ]
    res = ROOT / "bench" / "results" / "study_elastic_gate.json"
    res.parent.mkdir(parents=True, exist_ok=True)
    res.write_text(
        json.dumps(
            {"date": time.strftime("%Y-%m-%d %H:%M"), "resolution": rows, "material": mat}, indent=2
        )
        + "\n"
    )
    fig = ROOT / "docs" / "validation_figures" / "elastic_gate_study.png"
    fig.parent.mkdir(parents=True, exist_ok=True)
    _plot(rows + mat, fig)

    def table(rs):
        out = [
            "| run | fluid particles | peak dx (mm) | at t (s) | peak dx err | RMS dx / peak | "
            "peak dy (mm) | RMS dy / peak | iterations/window | wall time (s) |",
            "|---|---|---|---|---|---|---|---|---|---|",
        ]
        for r in rs:
            out.append(
                f"| {r['tag']} | {r['n_fluid_particles']} | {1e3 * r['peak_dx_m']:.1f} | "
                f"{r['peak_dx_time_s']:.3f} | {100 * r['peak_dx_rel_err']:.1f} % | "
                f"{100 * r['rms_dx_over_peak']:.1f} % | {1e3 * r['peak_dy_m']:.1f} | "
                f"{100 * r['rms_dy_over_peak']:.1f} % | {r['iterations_mean']:.2f} | "
                f"{r['wall_time_s']:.0f} |"
            )
        return out

    md = [
        "# elastic-gate: resolution study and material sensitivity",
        "",
        f"Generated by `python bench/study_elastic_gate.py` on {time.strftime('%Y-%m-%d %H:%M')}; "
        f"0–{args.t_end} s, serial-implicit + IQN-ILS, E = 12 MPa, ν = 0.4 unless stated. "
        "Experiment: Antoci et al. 2007 (peak dx 46.0 mm at 0.16 s, peak dy 17.1 mm). "
        "Limits of the case: peak dx within 10 %, RMS dx ≤ 12 %, RMS dy ≤ 20 % of the "
        "experimental peaks; published SPH–FEM/ISPH: 18–23 % and 27–33 %.",
        "",
        "## Resolution (solid mesh fixed, gate_thickness / 4)",
        "",
        *table(rows),
        "",
    ]
    if mat:
        md += [
            "## Material",
            "",
            *table([r for r in rows if abs(r["overrides"]["dx"] - 0.002) < 1e-12] + mat),
            "",
        ]
    md += ["![tip displacement, all runs](validation_figures/elastic_gate_study.png)", ""]
    (ROOT / "docs" / "elastic_gate.md").write_text("\n".join(md) + "\n")
    shutil.rmtree(RUNS / "unused", ignore_errors=True)
    print("\n".join(md))
    return 0


if __name__ == "__main__":
    sys.exit(main())
