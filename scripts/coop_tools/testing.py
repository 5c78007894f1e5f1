"""``scripts/coop test``: static checks, then the pytest suite, in the project's environment.

Runs ``ruff check``, ``ruff format --check``, ``mypy`` (strict on the numeric core, see
pyproject.toml) and ``pytest``. Extra arguments go to pytest (``scripts/coop test -m unit``).
pytest's exit code 5 (no test collected) is a failure: a suite that ran nothing did not pass.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time

from coop_tools.workspace import ROOT

__all__ = ["main"]

PYTEST_NO_TESTS = 5
#: Deadline of each step (s). It catches hangs; the whole suite took about 30 min on the
#: 2-core machine after the e2e tests of issues 10, 11 and 14 (over the 15-minute goal).
STEP_TIMEOUT_S = 3600.0
LINT_PATHS = ["src", "scripts", "scripts/coop", "tests"]
MYPY_PATHS = [
    "src/coop_stewart_sim/coop_stewart_sim",
    "src/coop_stewart_control/coop_stewart_control",
    "scripts/coop_tools",
]


def _step(name: str, cmd: list[str]) -> int:
    t0 = time.monotonic()
    print(f"coop test: {name}: {' '.join(cmd)}", flush=True)
    try:
        rc = subprocess.run(cmd, cwd=ROOT, timeout=STEP_TIMEOUT_S, check=False).returncode
    except subprocess.TimeoutExpired:
        print(f"coop test: {name} did not finish within {STEP_TIMEOUT_S:.0f} s", flush=True)
        return 1
    print(f"coop test: {name}: exit {rc} in {time.monotonic() - t0:.1f} s", flush=True)
    return rc


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="scripts/coop test",
        description="ruff, mypy, then pytest (extra arguments are passed to pytest)",
    )
    parser.add_argument("--no-lint", action="store_true", help="skip ruff and mypy")
    parser.add_argument(
        "--jobs",
        type=int,
        default=min(2, os.cpu_count() or 1),
        metavar="N",
        help="pytest workers (pytest-xdist; each worker has its own ROS_DOMAIN_ID; tests marked "
        "xdist_group run on one worker; default: 2 where there are 2 cores; 1: no workers)",
    )
    args, pytest_args = parser.parse_known_args(argv)
    if args.jobs > 1 and not any(a == "-n" or a.startswith("--numprocesses") for a in pytest_args):
        pytest_args = ["-n", str(args.jobs), "--dist", "loadgroup", *pytest_args]
    assert os.environ.get("ROS_AUTOMATIC_DISCOVERY_RANGE"), "run through scripts/coop"
    py = sys.executable
    failed: list[str] = []
    if not args.no_lint:
        checks = {
            "ruff check": [py, "-m", "ruff", "check", *LINT_PATHS],
            "ruff format": [py, "-m", "ruff", "format", "--check", *LINT_PATHS],
            "mypy": [py, "-m", "mypy", "--no-incremental", *MYPY_PATHS],
        }
        failed += [name for name, cmd in checks.items() if _step(name, cmd) != 0]
    rc = _step("pytest", [py, "-m", "pytest", *pytest_args])
    if rc == PYTEST_NO_TESTS:
        print("coop test: pytest collected no test: that is a failure", flush=True)
    if rc != 0:
        failed.append("pytest")
    if failed:
        print(f"coop test: FAILED: {', '.join(failed)}", flush=True)
        return 1
    print("coop test: all checks passed", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
