"""``scripts/coop sweep SPEC.yaml``: a parameter sweep or Monte Carlo study on Dask.

Steps: read the spec, expand and validate every case (a bad key or value names the case and
the key: exit 2, nothing runs), check the metric names against what a run produces, start a
loopback LocalCluster (or connect to ``--scheduler``), run every case that is not finished in
``--out``, then write the table, the figures and ``report.html``.

Exit status: 0 when every case is recorded (whatever its outcome: a stopped or failed case is a
result), 1 when some cases are still missing (a lost worker, a stall; rerun to complete them),
2 for bad input, 130 on Ctrl-C (finished cases are kept, the table is written).
"""

from __future__ import annotations

import argparse
import difflib
import shutil
import sys
import time
from pathlib import Path

from coop_tools.sweep.cases import Case, expand
from coop_tools.sweep.spec import SpecError, SweepSpec, load_spec
from coop_tools.sweep.store import CaseStore

__all__ = ["SweepOutput", "main", "prepare", "summarize"]

EXIT_BAD_INPUT = 2
EXIT_INCOMPLETE = 1
EXIT_INTERRUPTED = 130
#: Cases tried (2 steps each, in this process) to learn the metric names.
_METRIC_PROBES = 5


class SweepOutput:
    """What a sweep wrote: table paths, report, figures."""

    def __init__(
        self, table: Path, csv: Path, report: Path, n_figures: int, outcomes: dict[str, int]
    ) -> None:
        self.table, self.csv, self.report, self.n_figures = table, csv, report, n_figures
        #: number of cases per outcome (PENDING: not run yet)
        self.outcomes = outcomes


def prepare(spec_path: Path) -> tuple[SweepSpec, list[Case], tuple[str, ...]]:
    """Load the spec, expand its cases, check its metric names.

    Raises:
        SpecError: anything wrong with the spec or one of its cases (names the case and key).
    """
    from coop_tools.sweep.worker import metric_names

    spec = load_spec(spec_path)
    cases = expand(spec)
    # The names come from a 2-step run; the first case that completes a step gives them.
    known: list[str] = []
    for case in cases[:_METRIC_PROBES]:
        known = metric_names(case.scenario_json)
        if known:
            break
    if not known:
        print(
            f"coop sweep: warning: none of the first {_METRIC_PROBES} cases completes a step; "
            "metric names not checked",
            file=sys.stderr,
        )
        return spec, cases, tuple(spec.metrics)
    for m in spec.metrics:
        if m not in known:
            close = difflib.get_close_matches(m, known, n=3)
            hint = f"; did you mean {', '.join(close)}?" if close else ""
            raise SpecError(f"sweep spec {spec_path}: metrics: unknown metric {m!r}{hint}")
    return spec, cases, tuple(spec.metrics)


def summarize(
    spec: SweepSpec, cases: list[Case], store: CaseStore, spec_text: str, wall_s: float | None
) -> SweepOutput:
    """Table, figures and report of every case of ``spec`` in ``store``."""
    from coop_tools.sweep.figures import make_sweep_figures
    from coop_tools.sweep.report import write_sweep_report
    from coop_tools.sweep.table import build_table, write_table

    df = build_table(cases, store, spec.metrics)
    # The draws' scalar columns (a ball draw adds its components, name.x ...).
    draws = [c for c in df.columns if c.split(".")[0] in spec.draw_names] if cases else []
    parquet, csv = write_table(df, store.root)
    figs = make_sweep_figures(
        df,
        axes=spec.axes,
        draws=draws,
        metrics=spec.metrics,
        out=store.root / "figures",
    )
    params = [c for c in df.columns if c in cases[0].params] if cases else []
    report = write_sweep_report(
        df,
        name=spec.name,
        description=spec.description,
        spec_text=spec_text,
        param_columns=params,
        draws=draws,
        metrics=spec.metrics,
        figures=figs,
        out=store.root,
        wall_s=wall_s,
    )
    outcomes = {str(k): int(v) for k, v in df["outcome"].value_counts(sort=False).items()}
    return SweepOutput(parquet, csv, report, len(figs), outcomes)


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="scripts/coop sweep", description=__doc__.split("\n")[0] if __doc__ else None
    )
    ap.add_argument("spec", type=Path, help="sweep spec (YAML), e.g. studies/gains.yaml")
    ap.add_argument("--out", type=Path, default=None, help="folder (default: runs/sweep-<name>)")
    ap.add_argument(
        "--workers", type=int, default=None, help="local worker processes (default: one per core)"
    )
    ap.add_argument(
        "--scheduler", default=None, help="address of a running Dask scheduler (tcp://host:port)"
    )
    ap.add_argument("--bags", action="store_true", help="write each case's bag (~5 MB per sim s)")
    ap.add_argument(
        "--rerun-failed", action="store_true", help="run again the cases recorded as not FINISHED"
    )
    ap.add_argument(
        "--stall-timeout",
        type=float,
        default=None,
        help="give up when no case completes for this long, s (default 3600)",
    )
    ap.add_argument("--quiet", action="store_true", help="no progress display")
    return ap


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    from coop_tools.sweep import run

    if args.workers is not None and not 1 <= args.workers <= 1024:
        print(f"coop sweep: error: --workers must be 1..1024, got {args.workers}", file=sys.stderr)
        return EXIT_BAD_INPUT
    if args.scheduler is not None and args.workers is not None:
        print(
            "coop sweep: error: --workers is for the local cluster, not with --scheduler",
            file=sys.stderr,
        )
        return EXIT_BAD_INPUT
    if args.scheduler is not None and "://" not in args.scheduler:
        print(
            f"coop sweep: error: --scheduler needs tcp://host:port, got {args.scheduler!r}",
            file=sys.stderr,
        )
        return EXIT_BAD_INPUT
    stall = run.STALL_TIMEOUT_S if args.stall_timeout is None else args.stall_timeout
    if not stall > 0:
        print(f"coop sweep: error: --stall-timeout must be > 0, got {stall}", file=sys.stderr)
        return EXIT_BAD_INPUT
    try:
        spec, cases, metric_keys = prepare(args.spec)
    except SpecError as exc:
        print(f"coop sweep: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    out = args.out or Path("runs") / f"sweep-{spec.name}"
    store = CaseStore(out)
    store.cases_dir.mkdir(parents=True, exist_ok=True)
    spec_text = args.spec.read_text(encoding="utf-8")
    shutil.copyfile(args.spec, out / "spec.yaml")
    n_workers = args.workers or run.default_workers()
    todo = run.pending_cases(cases, store, bags=args.bags, rerun_failed=args.rerun_failed)
    n_ids = len({c.case_id for c in cases})
    where = args.scheduler or f"local cluster, {n_workers} worker(s) on {run.LOOPBACK}"
    print(
        f"coop sweep: {spec.name}: {len(cases)} cases, {n_ids - len(todo)} already done, "
        f"{len(todo)} to run" + (f" ({where})" if todo else "") + f" -> {out}",
        flush=True,
    )
    t0 = time.perf_counter()
    stats = run.RunStats(skipped=n_ids - len(todo))
    code = 0
    try:
        if todo:
            ctx = run.connect(args.scheduler) if args.scheduler else run.local_cluster(n_workers)
            with ctx as client:
                stats = run.run_cases(
                    todo,
                    client=client,
                    store=store,
                    metric_keys=metric_keys,
                    bags=args.bags,
                    stall_timeout_s=stall,
                    progress=not args.quiet,
                )
                stats.skipped = n_ids - len(todo)
        if stats.interrupted:
            raise KeyboardInterrupt
    except KeyboardInterrupt:
        print("coop sweep: interrupted; finished cases are kept, rerun to go on", file=sys.stderr)
        code = EXIT_INTERRUPTED
    except OSError as exc:  # scheduler unreachable, cluster could not start
        print(f"coop sweep: error: Dask: {exc}", file=sys.stderr)
        return EXIT_INCOMPLETE
    wall = time.perf_counter() - t0
    result = summarize(spec, cases, store, spec_text, wall)
    for msg in stats.messages:
        print(f"  {msg}", file=sys.stderr)
    counts = result.outcomes
    print(
        f"coop sweep: {spec.name}: {stats.submitted} run now ({stats.finished} finished, "
        f"{stats.failed} not), {stats.skipped} done before; {wall:.1f} s. All cases: "
        + ", ".join(f"{n} {o}" for o, n in counts.items())
    )
    if counts.get("PENDING", 0) and code == 0:
        code = EXIT_INCOMPLETE
    print(f"  files: {result.table}, {result.csv}, {result.report} ({result.n_figures} figures)")
    return code


if __name__ == "__main__":
    sys.exit(main())
