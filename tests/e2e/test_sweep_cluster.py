"""Sweeps on a real 2-worker Dask LocalCluster (loopback only): a grid with a failing case, an
exception recorded, resume, a worker process killed mid-sweep, and the command line.

Cases are short (0.05-0.4 s of sim time). The cluster is closed in every path (fixture
``finally``); every wait has a deadline.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import cloudpickle
import pandas as pd
import pytest
from coop_stewart_sim.scenario import scenario_from_data
from coop_tools import bag
from coop_tools.metrics import compute_metrics
from coop_tools.sim import simulate
from coop_tools.sweep import run
from coop_tools.sweep.cases import expand
from coop_tools.sweep.spec import load_spec
from coop_tools.sweep.store import CaseStore
from coop_tools.sweep.worker import flat_metrics
from distributed import Client

pytestmark = pytest.mark.e2e
ROOT = Path(__file__).resolve().parents[2]
DEADLINE_S = 120.0
METRICS = ("tracking.pos_err_final_m", "internal_wrench.force_max_last5s_N")

FAILING = """\
name: failing
base: paper
laws: [paper, distributed]
duration_s: 0.05
overrides:
  monitors.tracking.reaction: stop
grid:
  monitors.tracking.position_max_m: [0.1, 0.001]   # the run starts 10 mm off: 1 mm stops it
metrics: [tracking.pos_err_final_m, internal_wrench.force_max_last5s_N]
"""
LONGER = """\
name: longer
base: paper
laws: [paper]
duration_s: 0.4
grid:
  control.lambda_rad_s: [6.0, 7.0, 8.0, 9.0, 10.0, 11.0]
metrics: [tracking.pos_err_final_m]
"""

# The stand-in task below travels by value: the workers need not import this test module.
cloudpickle.register_pickle_by_value(sys.modules[__name__])


def raising_task(scenario_json: str, bag_dir: str | None) -> dict[str, object]:
    raise ArithmeticError(f"stand-in failure for a case of {len(scenario_json)} characters")


@pytest.fixture(scope="module")
def client() -> Iterator[Client]:
    with run.local_cluster(2) as c:
        yield c


def _spec(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "spec.yaml"
    path.write_text(text)
    return path


def _listening_ports(pids: list[int]) -> list[str]:
    """Local addresses of the TCP sockets in LISTEN state owned by ``pids`` (hex from /proc)."""
    inodes: set[str] = set()
    for pid in pids:
        fd_dir = Path(f"/proc/{pid}/fd")
        for fd in fd_dir.iterdir():
            try:
                target = os.readlink(fd)
            except OSError:
                continue
            if target.startswith("socket:["):
                inodes.add(target[8:-1])
    found = []
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        for line in Path(table).read_text().splitlines()[1:]:
            cols = line.split()
            if cols[3] == "0A" and cols[9] in inodes:  # 0A = LISTEN
                found.append(f"{table[-4:]} {cols[1]}")
    return found


def test_cluster_listens_on_loopback_only(client: Client) -> None:
    pids = [os.getpid(), *client.run(os.getpid).values()]
    assert len(pids) == 3
    addrs = _listening_ports(pids)
    # scheduler, its HTTP routes, 2 nannies, 2 workers at least
    assert len(addrs) >= 6, addrs
    for a in addrs:
        kind, local = a.split()
        host = local.split(":")[0]
        assert host == ("0100007F" if kind == "/tcp" else "00000000000000000000000001000000"), a


def test_grid_sweep_records_every_case_and_the_stopped_ones(client: Client, tmp_path: Path) -> None:
    cases = expand(load_spec(_spec(tmp_path, FAILING)))
    store = CaseStore(tmp_path / "out")
    todo = run.pending_cases(cases, store)
    assert len(todo) == 4
    stats = run.run_cases(todo, client=client, store=store, metric_keys=METRICS, progress=False)
    assert (stats.submitted, stats.finished, stats.failed, stats.lost) == (4, 2, 2, [])
    for case in cases:
        res = store.result(case)
        assert res is not None
        if case.params["monitors.tracking.position_max_m"] == 0.001:
            assert res["outcome"] == "STOPPED"
            assert "monitor tracking" in res["message"]
            assert res["steps_done"] < 50
        else:
            assert res["outcome"] == "FINISHED" and res["steps_done"] == 50
            # What came back over the wire is what the same scenario gives in this process.
            scn = scenario_from_data(json.loads(case.scenario_json), source="test")
            series, _ = simulate(scn, law=case.law)
            ref = flat_metrics(compute_metrics(series))
            got = store.metrics_of(case)
            assert got is not None
            for key in (*METRICS, "estimate.theta_final.0", "legs.force_abs_max_N"):
                assert got[key] == pytest.approx(ref[key], rel=1e-12, abs=1e-15), key


def test_bags_only_when_asked_and_readable(client: Client, tmp_path: Path) -> None:
    cases = expand(load_spec(_spec(tmp_path, FAILING)))[:1]
    store = CaseStore(tmp_path / "out")
    run.run_cases(cases, client=client, store=store, metric_keys=METRICS, progress=False)
    assert not store.bag_dir(cases[0]).exists()
    # Asked for bags now: the finished case without one runs again, and writes it.
    todo = run.pending_cases(cases, store, bags=True)
    assert todo == cases
    run.run_cases(todo, client=client, store=store, metric_keys=METRICS, bags=True, progress=False)
    series = bag.read_bag(store.bag_dir(cases[0]))
    assert series.n_steps == 50
    res = store.result(cases[0])
    assert res is not None and res["outcome"] == "FINISHED"
    assert run.pending_cases(cases, store, bags=True) == []


def test_a_case_that_raises_is_recorded_and_the_sweep_goes_on(
    client: Client, tmp_path: Path
) -> None:
    cases = expand(load_spec(_spec(tmp_path, FAILING)))
    store = CaseStore(tmp_path / "out")
    todo = run.pending_cases(cases, store)
    stats = run.run_cases(
        todo, client=client, store=store, metric_keys=METRICS, progress=False, task=raising_task
    )
    assert (stats.finished, stats.failed, stats.lost) == (0, 4, [])
    for case in cases:
        res = store.result(case)
        assert res is not None and res["outcome"] == "ERROR"
        assert res["message"].startswith("ArithmeticError: stand-in failure")
    # Recorded failures are results: not rerun, unless asked.
    assert run.pending_cases(cases, store) == []
    assert len(run.pending_cases(cases, store, rerun_failed=True)) == 4


def test_rerun_skips_finished_cases_and_completes_the_rest(client: Client, tmp_path: Path) -> None:
    cases = expand(load_spec(_spec(tmp_path, FAILING)))
    store = CaseStore(tmp_path / "out")
    run.run_cases(
        run.pending_cases(cases, store),
        client=client,
        store=store,
        metric_keys=METRICS,
        progress=False,
    )
    assert run.pending_cases(cases, store) == []
    stamps = {c.case_id: (store.case_dir(c) / "result.json").stat().st_mtime_ns for c in cases}
    # One case lost its result (as if its worker died before recording): only it runs again.
    gone = cases[2]
    (store.case_dir(gone) / "result.json").unlink()
    todo = run.pending_cases(cases, store)
    assert [c.case_id for c in todo] == [gone.case_id]
    stats = run.run_cases(todo, client=client, store=store, metric_keys=METRICS, progress=False)
    assert stats.submitted == 1
    for c in cases:
        mtime = (store.case_dir(c) / "result.json").stat().st_mtime_ns
        assert (mtime != stamps[c.case_id]) == (c.case_id == gone.case_id)


def test_worker_killed_mid_sweep_loses_only_that_case(client: Client, tmp_path: Path) -> None:
    cases = expand(load_spec(_spec(tmp_path, LONGER)))
    store = CaseStore(tmp_path / "out")
    todo = run.pending_cases(cases, store)
    outcome: dict[str, object] = {}

    def sweep() -> None:
        outcome["stats"] = run.run_cases(
            todo, client=client, store=store, metric_keys=METRICS[:1], progress=False
        )

    pids = client.run(os.getpid)
    thread = threading.Thread(target=sweep, daemon=True)
    thread.start()
    deadline = time.monotonic() + DEADLINE_S
    victim_key = victim_addr = None
    while victim_key is None:
        assert time.monotonic() < deadline, "no case started on a worker"
        for addr, keys in client.processing().items():
            done = sum(store.result(c) is not None for c in cases)
            if keys and done >= 1:  # mid-sweep: one case recorded, another one running
                victim_addr, victim_key = addr, next(iter(keys))
                break
        time.sleep(0.02)
    t_kill = time.time()
    os.kill(pids[victim_addr], signal.SIGKILL)
    thread.join(DEADLINE_S)
    assert not thread.is_alive(), "the sweep did not end after a worker was killed"
    # The killed worker's case was rescheduled (Dask) or is missing (then the rerun does it);
    # nothing else was lost.
    stats = outcome["stats"]
    assert isinstance(stats, run.RunStats)
    assert len(stats.lost) <= 1
    rest = run.pending_cases(cases, store)
    assert [c.case_id for c in rest] == list(stats.lost)
    if rest:
        run.run_cases(rest, client=client, store=store, metric_keys=METRICS[:1], progress=False)
    victim = next(c for c in cases if c.case_id in str(victim_key))
    for c in cases:
        res = store.result(c)
        assert res is not None and res["outcome"] == "FINISHED", c.label
        assert res["steps_done"] == 400
    # The victim's recorded result comes from a process that was not killed: it was run again.
    # Unless the victim had finished just before the kill (the scheduler's log of the task has
    # it in memory before the kill; the race the fresh-clone CI met once): then its result came
    # from the killed worker in time, or was lost with it and computed again, and only its
    # outcome (FINISHED, 400 steps, above) can be checked.
    key = victim_key

    def finished_before_kill(dask_scheduler: Any) -> bool:
        return any(t[2] == "memory" and t[-1] < t_kill for t in dask_scheduler.story(key))

    if not client.run_on_scheduler(finished_before_kill):
        assert store.result(victim)["pid"] != pids[victim_addr]  # type: ignore[index]


def _coop(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "coop_tools.sweep", *args],
        capture_output=True,
        text=True,
        timeout=DEADLINE_S * 2,
        cwd=ROOT,
        check=False,
    )


def test_command_line_writes_table_figures_report_and_a_rerun_does_no_work(
    tmp_path: Path,
) -> None:
    spec = _spec(tmp_path, FAILING)
    out = tmp_path / "out"
    first = _coop(str(spec), "--out", str(out), "--workers", "2", "--quiet")
    assert first.returncode == 0, first.stderr
    assert "4 to run" in first.stdout and "2 FINISHED, 2 STOPPED" in first.stdout
    df = pd.read_parquet(out / "table.parquet")
    csv = pd.read_csv(out / "table.csv")
    assert len(df) == len(csv) == 4
    assert list(df.columns[:5]) == [
        "case",
        "case_id",
        "law",
        "monitors.tracking.position_max_m",
        "outcome",
    ]
    for m in METRICS:
        assert df[m].notna().sum() >= 2
    assert sorted(df["outcome"]) == ["FINISHED", "FINISHED", "STOPPED", "STOPPED"]
    assert (out / "report.html").stat().st_size > 10_000
    assert len(list((out / "figures").glob("line_*.png"))) == len(METRICS)  # one axis
    assert not any(out.glob("cases/*/bag"))
    second = _coop(str(spec), "--out", str(out), "--quiet")
    assert second.returncode == 0, second.stderr
    assert "4 already done, 0 to run" in second.stdout
    assert "local cluster" not in second.stdout  # nothing started


def test_command_line_bad_case_is_exit_2_naming_case_and_key(tmp_path: Path) -> None:
    spec = _spec(tmp_path, FAILING.replace("[0.1, 0.001]", "[0.1, -3.0]"))
    res = _coop(str(spec), "--out", str(tmp_path / "out"))
    assert res.returncode == 2
    assert "case 2 (law=paper, monitors.tracking.position_max_m=-3)" in res.stderr
    assert "monitors.tracking.position_max_m" in res.stderr
    assert not (tmp_path / "out").exists()
    bad_metric = _spec(tmp_path, FAILING.replace("pos_err_final_m", "pos_error_final_m"))
    res = _coop(str(bad_metric), "--out", str(tmp_path / "out"))
    assert res.returncode == 2 and "did you mean tracking.pos_err_final_m" in res.stderr


def test_command_line_on_an_existing_scheduler(client: Client, tmp_path: Path) -> None:
    address = client.scheduler.address
    assert address.startswith(f"tcp://{run.LOOPBACK}:")
    spec = _spec(tmp_path, FAILING.replace("laws: [paper, distributed]", "laws: [paper]"))
    res = _coop(str(spec), "--out", str(tmp_path / "out"), "--scheduler", address, "--quiet")
    assert res.returncode == 0, res.stderr
    assert f"({address})" in res.stdout and "1 FINISHED, 1 STOPPED" in res.stdout
    # The scheduler's workers ran them (their pids), and the cluster is still there afterwards.
    pids = set(client.run(os.getpid).values())
    recorded = [json.loads(p.read_text()) for p in (tmp_path / "out").glob("cases/*/result.json")]
    assert len(recorded) == 2 and {r["pid"] for r in recorded} <= pids
    bad = _coop(str(spec), "--scheduler", "localhost:1")
    assert bad.returncode == 2 and "tcp://host:port" in bad.stderr


def test_ctrl_c_keeps_finished_cases_writes_the_table_and_leaves_no_worker(
    tmp_path: Path,
) -> None:
    spec = _spec(tmp_path, LONGER)
    out = tmp_path / "out"
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "coop_tools.sweep",
            str(spec),
            "--out",
            str(out),
            "--workers",
            "2",
            "--quiet",
        ],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        deadline = time.monotonic() + DEADLINE_S
        while not list(out.glob("cases/*/result.json")):
            assert proc.poll() is None, proc.communicate()
            assert time.monotonic() < deadline, "no case finished"
            time.sleep(0.05)
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=DEADLINE_S)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=DEADLINE_S)
    assert proc.returncode == 130, err
    assert "interrupted" in err
    df = pd.read_csv(out / "table.csv")
    recorded = [json.loads(p.read_text()) for p in out.glob("cases/*/result.json")]
    assert 1 <= len(recorded) <= 6
    assert (df["outcome"] == "FINISHED").sum() == len(recorded)
    assert (df["outcome"] == "PENDING").sum() == 6 - len(recorded)
    # The workers that ran them are gone.
    for r in recorded:
        assert not Path(f"/proc/{r['pid']}").exists() or _is_zombie(r["pid"]), r["pid"]


def _is_zombie(pid: int) -> bool:
    try:
        return Path(f"/proc/{pid}/stat").read_text().split()[2] == "Z"
    except OSError:
        return True
