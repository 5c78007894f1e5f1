"""The reproduction page ``docs/paper.md``: the paper's section IV claims against our runs.

``scripts/coop paper-page`` runs the ``paper`` scenario twice in the embedded simulation (the
paper's law and the distributed law), and the paper's literal equations (finding B) for a short
time, then writes

- ``docs/paper/``: the figures (the paper's Figs. 2-7 with both laws overlaid, and more) and the
  literal-law figure;
- ``docs/paper_data.json``: every number the page states, each run's ``metrics.json`` content and
  the scenario limits the verdicts use;
- ``docs/paper.md``: rendered from ``paper_data.json`` alone by :func:`render_page`, so no number
  on the page is typed by hand (a test re-renders it and compares).

The verdicts (:func:`verdicts`) are pure functions of those numbers and of named thresholds.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from coop_tools.series import RunSeries

__all__ = [
    "LITERAL_S",
    "Verdict",
    "main",
    "paper_numbers",
    "render_page",
    "verdicts",
]

#: Seconds of the literal-law run: long enough to see the object fall (finding B).
LITERAL_S = 0.4
#: The paper's z_d period (eq. 38): the time at which the page reads the tracking error.
PERIOD_Z_S = 4.0 * math.pi
#: Leg forces are judged after the start transient (the initial offsets are ours).
SETTLE_S = 1.0
#: "Converged": the position error at t = 4 pi s below this (m).
TRACKING_TOL_M = 1e-3
#: "Zero" internal error (N): round-off of the distributed law; above it the error is real.
ZERO_INTERNAL_N = 1e-6
#: "Converged" estimate: relative error below this.
ESTIMATE_TOL_REL = 0.01
#: The object "falls" under the literal law: z below the path by more than this (m).
FALL_M = 0.2

PHYSICS = "../../shared/PHYSICS.md"  # from docs/ of the project to the shared folder


@dataclass(frozen=True)
class Verdict:
    """One claim of the paper, our evidence and our verdict."""

    claim: str
    figure: str
    number: str
    verdict: str  # "holds" | "holds with a correction" | "does not hold"
    finding: str


def _pos_err_at(series: RunSeries, t: float) -> float:
    k = min(series.n_steps - 1, round(t / series.info.dt_s))
    return float(np.linalg.norm(series.p_W[k] - series.p_d_W[k]))


def paper_numbers(series: RunSeries, metrics: dict[str, Any]) -> dict[str, float]:
    """The numbers the page states for one run (SI units)."""
    k0 = min(series.n_steps - 1, round(SETTLE_S / series.info.dt_s))
    forces = series.leg_force[k0:]
    iw, est = metrics["internal_wrench"], metrics["estimate"]
    return {
        "pos_err_initial_m": _pos_err_at(series, 0.0),
        "pos_err_at_4pi_m": _pos_err_at(series, PERIOD_Z_S),
        "pos_err_rms_last5s_m": metrics["tracking"]["pos_err_rms_last5s_m"],
        "ori_err_final_rad": metrics["tracking"]["ori_err_final_rad"],
        "internal_force_max_last5s_N": iw["force_max_last5s_N"],
        "internal_moment_max_last5s_Nm": iw["moment_max_last5s_Nm"],
        "internal_error_force_max_last5s_N": iw["error_force_max_last5s_N"],
        "internal_error_moment_max_last5s_Nm": iw["error_moment_max_last5s_Nm"],
        "mass_final_kg": est["theta_final"][0],
        "mass_true_kg": est["theta_true"][0],
        "inertia_err_final_rel": est["inertia_err_final_rel"],
        "leg_force_min_after_1s_N": float(forces.min()),
        "leg_force_max_after_1s_N": float(forces.max()),
        "stroke_margin_min_m": metrics["legs"]["stroke_margin_min_m"],
        "cond_H_max": metrics["cond_H_max"],
    }


def _si(x: float, unit: str) -> str:
    return f"{x:.3g} {unit}"


def verdicts(data: dict[str, Any]) -> list[Verdict]:
    """The paper's claims with our numbers and verdicts (pure function of ``data``)."""
    p, d = data["runs"]["paper"]["numbers"], data["runs"]["distributed"]["numbers"]
    lim, lit = data["limits"], data["literal"]
    out = []
    tracked = all(r["pos_err_at_4pi_m"] < TRACKING_TOL_M for r in (p, d))
    out.append(
        Verdict(
            "Tracking converges (Figs. 2-4)",
            "fig2_object_x.png, fig3_object_y.png, fig4_object_z.png",
            f"position error at t = 4 pi s: {_si(p['pos_err_at_4pi_m'], 'm')} (paper law), "
            f"{_si(d['pos_err_at_4pi_m'], 'm')} (distributed), from "
            f"{_si(p['pos_err_initial_m'], 'm')} at t = 0",
            "holds with a correction" if tracked else "does not hold",
            "B (sign of F_e); the residual is the O(dt) error of the 1 kHz loop",
        )
    )
    out.append(
        Verdict(
            "Orientation held at R_d = I (Fig. 5)",
            "fig5_euler_zyx.png",
            f"orientation error (rotation angle) at the end: {_si(p['ori_err_final_rad'], 'rad')} "
            "(paper law)",
            "holds" if p["ori_err_final_rad"] < 1e-6 else "does not hold",
            "C (orientation error on SO(3))",
        )
    )
    bounded = (
        p["internal_force_max_last5s_N"] < lim["internal_force_max_N"]
        and p["internal_moment_max_last5s_Nm"] < lim["internal_moment_max_Nm"]
    )
    out.append(
        Verdict(
            "Internal forces stay in an allowable bound (Fig. 6)",
            "fig6_internal_wrench_grasp1.png",
            f"largest internal force / moment over the last 5 s: "
            f"{_si(p['internal_force_max_last5s_N'], 'N')} / "
            f"{_si(p['internal_moment_max_last5s_Nm'], 'N m')} (paper law; bound "
            f"{_si(lim['internal_force_max_N'], 'N')} / "
            f"{_si(lim['internal_moment_max_Nm'], 'N m')}), "
            f"{_si(d['internal_force_max_last5s_N'], 'N')} / "
            f"{_si(d['internal_moment_max_last5s_Nm'], 'N m')} (distributed)",
            "holds" if bounded else "does not hold",
            "G (the paper's law makes internal wrenches), H (sign and projection of (32))",
        )
    )
    paper_zero = p["internal_error_force_max_last5s_N"] < ZERO_INTERNAL_N
    out.append(
        Verdict(
            "(35): the internal error e_f goes to zero (paper law)",
            "fig6_internal_wrench_grasp1.png, internal_physical.png",
            f"largest internal error over the last 5 s: "
            f"{_si(p['internal_error_force_max_last5s_N'], 'N')}, "
            f"{_si(p['internal_error_moment_max_last5s_Nm'], 'N m')}",
            "holds" if paper_zero else "does not hold",
            "I (a pure integral loop leaves e_f = s/(s + K_f) d(t), bounded, not zero)",
        )
    )
    dist_zero = d["internal_error_force_max_last5s_N"] < ZERO_INTERNAL_N
    out.append(
        Verdict(
            "(35) with the distributed law (ours)",
            "fig6_internal_wrench_grasp1.png",
            f"largest internal error over the last 5 s: "
            f"{_si(d['internal_error_force_max_last5s_N'], 'N')}",
            "holds with a correction" if dist_zero else "does not hold",
            "G (distributed law: internal error zero by construction with exact platforms)",
        )
    )
    worst = max(abs(r[k]) for r in (p, d) for k in ("leg_force_min_after_1s_N",))
    worst = max(worst, *(abs(r["leg_force_max_after_1s_N"]) for r in (p, d)))
    acceptable = worst <= lim["force_continuous_N"]
    out.append(
        Verdict(
            "Leg forces are acceptable (Fig. 7)",
            "fig7_leg_forces_platform2.png",
            f"after the first second: {p['leg_force_min_after_1s_N']:.0f} .. "
            f"{p['leg_force_max_after_1s_N']:.0f} N (paper law), "
            f"{d['leg_force_min_after_1s_N']:.0f} .. {d['leg_force_max_after_1s_N']:.0f} N "
            f"(distributed); rating {lim['force_continuous_N']:.0f} N continuous",
            "holds" if acceptable else "does not hold",
            "A, E (correct platform dynamics with leg inertia); forces differ leg to leg",
        )
    )
    mass_ok = abs(p["mass_final_kg"] - p["mass_true_kg"]) / p["mass_true_kg"] < ESTIMATE_TOL_REL
    out.append(
        Verdict(
            "(30): the mass estimate converges to the true mass",
            "estimates.png",
            f"final mass estimate {p['mass_final_kg']:.3f} kg (true {p['mass_true_kg']:.0f} kg, "
            f"from {data['initial_mass_kg']:.0f} kg)",
            "holds" if mass_ok else "does not hold",
            "J (the proof needs corrections; convergence needs excitation)",
        )
    )
    inertia_ok = p["inertia_err_final_rel"] < ESTIMATE_TOL_REL
    out.append(
        Verdict(
            "(30): the inertia estimate converges to the true inertia",
            "estimates.png",
            f"final inertia error {100 * p['inertia_err_final_rel']:.1f} % (relative, Frobenius)",
            "holds" if inertia_ok else "does not hold",
            "K, M (R_d = I leaves the inertia unexcited; eq. 37 is not realizable)",
        )
    )
    out.append(
        Verdict(
            "The paper's literal equations (10)/(15) on the true plant",
            "literal_law_z.png",
            f"after {lit['duration_s']:.2g} s the object is "
            f"{_si(lit['z_drop_m'], 'm')} below its path ({lit['outcome']})",
            "does not hold" if lit["fell"] else "holds",
            "B (the object's inertia and weight are subtracted)",
        )
    )
    return out


def _anchor(finding: str) -> str:
    return f"[{finding}]({PHYSICS}#0-findings-at-a-glance)"


def _figure_links(figure: str) -> str:
    return ", ".join(f"[{name.removesuffix('.png')}](paper/{name})" for name in figure.split(", "))


def render_page(data: dict[str, Any]) -> str:
    """``docs/paper.md`` from ``paper_data.json`` alone (deterministic)."""
    from coop_tools.figures import caption

    p, d = data["runs"]["paper"]["numbers"], data["runs"]["distributed"]["numbers"]
    rows = [
        f"| {v.claim} | {_figure_links(v.figure)} | {v.number} | **{v.verdict}** | "
        f"[{v.finding}]({PHYSICS}) |"
        for v in verdicts(data)
    ]
    table = [f"| `{k}` | {p[k]:.6g} | {d[k]:.6g} |" for k in sorted(p)]
    figures = []
    for name in data["figures"]:
        text = LITERAL_CAPTION if name == "literal_law_z.png" else caption(name)
        figures += [f"![{name}](paper/{name})", "", f"*{text}*", ""]
    return "\n".join(
        [
            "# Reproducing the paper's section IV experiment",
            "",
            "Generated by `scripts/coop paper-page` from two embedded runs of scenario `paper` "
            f"({data['duration_s']:g} s at {1.0 / data['dt_s']:g} Hz; the paper's law and our "
            f"distributed law) and a {data['literal']['duration_s']:g} s run of the paper's "
            "literal equations. Every number below comes from `docs/paper_data.json`, which the "
            "same command wrote (a test re-renders this page from it); do not edit by hand.",
            "",
            "The scenario is the paper's experiment value by value (PHYSICS.md section 7); the "
            "initial state (on the path, moving with it, offset by +10 mm in x, -20 mm in z and "
            "1 deg about x), the rate and the duration are ours. Figures overlay the paper law "
            "(solid) and the distributed law (dashed). Findings A-M are in PHYSICS.md section 0.",
            "",
            "| paper's claim | our figure | our number | verdict | PHYSICS.md finding |",
            "|---|---|---|---|---|",
            *rows,
            "",
            "## The numbers, both laws (SI units)",
            "",
            "| number | paper law | distributed law |",
            "|---|---|---|",
            *table,
            "",
            "## The figures",
            "",
            *figures,
        ]
    )


LITERAL_CAPTION = (
    "Finding B: object height under the paper's literal equations (10)/(15) against the "
    "corrected law and the desired z_d; the literal law subtracts the object's weight."
)


def _literal_figure(good: RunSeries, bad: RunSeries, out: Path) -> Path:
    fig = Figure(figsize=(8.0, 4.5), dpi=110)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1)
    ax.plot(good.t, good.p_d_W[:, 2], color="black", linestyle=":", label="desired z_d")
    ax.plot(good.t, good.p_W[:, 2], label="corrected law (ours)")
    ax.plot(bad.t, bad.p_W[:, 2], label="paper's literal (10)/(15)")
    ax.set_xlabel("t (s)")
    ax.set_ylabel("object z (m, world)")
    ax.set_title("Finding B: the paper's literal equations drop the object")
    ax.legend()
    ax.grid(True, alpha=0.3)
    path = out / "literal_law_z.png"
    fig.savefig(path)
    return path


def generate(*, docs: Path, duration_s: float | None = None) -> dict[str, Any]:
    """Run the three simulations, write figures, ``paper_data.json`` and ``paper.md``."""
    from coop_stewart_sim.scenario import load_scenario

    from coop_tools import figures, metrics
    from coop_tools.progress import progress_bar
    from coop_tools.sim import simulate

    scn = load_scenario("paper")
    if duration_s is not None:
        scn = scn.with_overrides(duration_s=duration_s)
    runs: dict[str, Any] = {}
    series: dict[str, RunSeries] = {}
    for law in ("paper", "distributed"):
        with progress_bar(scn.steps, f"simulating ({law} law)") as tick:
            s, outcome = simulate(scn, law=law, progress=tick)
        if outcome.state != "FINISHED":
            raise RuntimeError(f"paper / {law}: {outcome.state}: {outcome.message}")
        m = metrics.compute_metrics(s, wall_s=outcome.wall_s)
        m.pop("wall_s"), m.pop("real_time_factor")  # machine-dependent: not on the page
        series[law] = s
        runs[law] = {"numbers": paper_numbers(s, m), "metrics": metrics.jsonable(m)}
    lit_steps = round(LITERAL_S / scn.dt_s)
    bad, out_bad = simulate(scn, law="paper_literal", steps=lit_steps)
    k = max(0, bad.n_steps - 1)
    drop = float(bad.p_d_W[k, 2] - bad.p_W[k, 2]) if bad.n_steps else math.nan
    literal = {
        "duration_s": bad.n_steps * scn.dt_s,
        "z_drop_m": drop,
        "outcome": out_bad.state,
        "fell": bool(out_bad.state == "FAULT" or drop > FALL_M),
    }
    out = docs / "paper"
    out.mkdir(parents=True, exist_ok=True)
    figs = figures.make_figures(series["paper"], out, compare=series["distributed"])
    good = series["paper"].truncated(max(bad.n_steps, 1))
    figs.append(_literal_figure(good, bad, out))
    mon = scn.monitors.internal_error
    hx = scn.hexapod
    data = {
        "scenario": scn.name,
        "duration_s": scn.duration_s,
        "initial_mass_kg": scn.control.adaptation.theta_initial[0],
        "dt_s": scn.dt_s,
        "limits": {
            "internal_force_max_N": mon.force_max_N,
            "internal_moment_max_Nm": mon.moment_max_Nm,
            "force_continuous_N": hx.force_continuous_N,
            "force_peak_N": hx.force_peak_N,
        },
        "literal": literal,
        "runs": runs,
        "figures": [f.name for f in figs],
    }
    (docs / "paper_data.json").write_text(json.dumps(data, indent=1, sort_keys=True) + "\n")
    (docs / "paper.md").write_text(render_page(data))
    return data


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="scripts/coop paper-page",
        description="Run the paper's experiment with both laws and write docs/paper.md.",
    )
    ap.add_argument("--docs", type=Path, default=Path("docs"), help="folder (default: docs)")
    ap.add_argument("--duration", type=float, default=None, help="simulated s (default: 20)")
    args = ap.parse_args(argv)
    if args.duration is not None and not args.duration > SETTLE_S + LITERAL_S:
        print(
            f"coop paper-page: error: --duration {args.duration} must exceed "
            f"{SETTLE_S + LITERAL_S:g} s (leg forces are read after {SETTLE_S:g} s)",
            file=sys.stderr,
        )
        return 2
    data = generate(docs=args.docs, duration_s=args.duration)
    for v in verdicts(data):
        print(f"  {v.verdict:<24} {v.claim}")
    print(f"coop paper-page: wrote {args.docs / 'paper.md'} and {args.docs / 'paper_data.json'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
