"""``scripts/coop analyze BAG [BAG_B] [--out DIR]``: metrics, figures and a report of run bags.

Reads BAG (and BAG_B, the comparison) with :func:`coop_tools.bag.read_bag`, then writes into DIR
(default: BAG's parent folder + ``/analysis``): ``metrics.json`` of BAG (``metrics_b.json`` of
BAG_B), the figures of :mod:`coop_tools.figures`, ``animation.gif`` of BAG
(:mod:`coop_tools.animation`; ``--no-animation`` skips it, a bag recorded before the scene
existed has none) and ``report.md`` / ``report.html``. Progress bars appear on a terminal only.
Bad input (a missing path, not a bag, a missing topic, a non-positive animation option) is a
one-line error naming it, exit code 2; so is an output folder that is a file, cannot be
created, is in use, or exists with files not made by ``scripts/coop`` (``--force`` writes into
it anyway; see :mod:`coop_tools.outdir`). A write that fails midway (disk full) is exit code 1.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from coop_tools import outdir
from coop_tools.animation import DEFAULT_FPS, DEFAULT_SPEED, AnimationError, render_animation
from coop_tools.bag import BagError, read_bag
from coop_tools.figures import make_figures
from coop_tools.metrics import compute_metrics, write_metrics
from coop_tools.report import write_report
from coop_tools.series import RunSeries

__all__ = ["EXIT_BAD_INPUT", "EXIT_OUTPUT_ERROR", "PROG", "default_out_dir", "main"]

PROG = "scripts/coop analyze"
EXIT_BAD_INPUT = 2
EXIT_OUTPUT_ERROR = 1
OUT_DIR_NAME = "analysis"
ANIMATION_FILE = "animation.gif"


def default_out_dir(bag: Path) -> Path:
    """BAG's parent folder + ``/analysis``."""
    return bag.resolve().parent / OUT_DIR_NAME


def _wall_s(series: RunSeries) -> float | None:
    """Wall-clock time of the run if the bag's RunInfo.extra records it (``wall_s``)."""
    value = series.info.extra.get("wall_s")
    return float(value) if isinstance(value, int | float) and value > 0 else None


def _error(message: str, code: int) -> int:
    print(f"{PROG}: error: {message}", file=sys.stderr)
    return code


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog=PROG,
        description="metrics, figures (the paper's Figs. 2-7 and more) and a report of run bags",
    )
    parser.add_argument("bag", type=Path, help="run bag: rosbag2 directory, .mcap or .db3 file")
    parser.add_argument(
        "bag_b", nargs="?", type=Path, default=None, help="second bag, overlaid for comparison"
    )
    parser.add_argument(
        "--out", type=Path, default=None, help="output folder (default: BAG's parent/analysis)"
    )
    parser.add_argument(
        "--force",
        action="store_true",
        help="write into an existing folder not made by scripts/coop (files of the same names "
        "are overwritten)",
    )
    parser.add_argument(
        "--no-animation", action="store_true", help="skip animation.gif (the slowest part)"
    )
    parser.add_argument(
        "--animation-fps", type=float, default=DEFAULT_FPS, help="frames per second of the GIF"
    )
    parser.add_argument(
        "--animation-speed",
        type=float,
        default=DEFAULT_SPEED,
        help="seconds of sim time per second of the GIF",
    )
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # --help or a usage error (argparse printed it)
        return exc.code if isinstance(exc.code, int) else EXIT_BAD_INPUT
    for option in ("animation_fps", "animation_speed"):
        value = getattr(args, option)
        if not (value > 0.0 and value < float("inf")):
            name = "--" + option.replace("_", "-")
            return _error(f"{name} must be a positive number, got {value}", EXIT_BAD_INPUT)
    bags: list[Path] = [args.bag] if args.bag_b is None else [args.bag, args.bag_b]
    for bag in bags:
        if not bag.exists():
            return _error(f"bag not found: {bag}", EXIT_BAD_INPUT)
    out: Path = args.out if args.out is not None else default_out_dir(args.bag)
    progress = sys.stderr.isatty()

    series: list[RunSeries] = []
    metrics = []
    for bag in bags:
        try:
            run = read_bag(bag, progress=progress)
            metrics.append(compute_metrics(run, wall_s=_wall_s(run)))
        except BagError as exc:
            hint = ""
            if str(exc).startswith("not a readable"):
                hint = (
                    f"; a bag whose recorder was killed (no metadata.yaml, or a cut mcap) is "
                    f"rewritten as a complete one by scripts/coop recover {bag}"
                )
            return _error(f"{exc}{hint}", EXIT_BAD_INPUT)
        except ValueError as exc:  # data a bag can hold but no metric can use (zero quaternion)
            return _error(f"{bag}: {exc}", EXIT_BAD_INPUT)
        series.append(run)

    try:
        claimed = outdir.claim(
            out,
            command="scripts/coop analyze",
            run_id=outdir.new_run_id(),
            force=args.force,
            protect=bags,
        )
    except outdir.OutputError as exc:
        return _error(str(exc), EXIT_BAD_INPUT)
    try:
        metric_paths = [write_metrics(metrics[0], out / "metrics.json")]
        if len(metrics) == 2:
            metric_paths.append(write_metrics(metrics[1], out / "metrics_b.json"))
        compare = series[1] if len(series) == 2 else None
        figures = make_figures(series[0], out, compare, progress=progress)
        anim = None
        if not args.no_animation:
            try:
                anim = render_animation(
                    series[0],
                    out / ANIMATION_FILE,
                    fps=args.animation_fps,
                    speed=args.animation_speed,
                    progress=progress,
                )
            except AnimationError as exc:
                print(f"{PROG}: animation skipped: {exc}", file=sys.stderr)
        md, html = write_report(series, metrics, figures, out, animation=anim)
    except OSError as exc:
        return _error(
            f"cannot write into {out}: {outdir.describe_os_error(exc)}", EXIT_OUTPUT_ERROR
        )
    finally:
        claimed.release()

    print(f"{PROG}: metrics: {', '.join(str(p) for p in metric_paths)}")
    print(f"{PROG}: figures: {len(figures)} PNG files in {out}")
    if anim is not None:
        print(f"{PROG}: animation: {anim}")
    print(f"{PROG}: report: {md}, {html}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
