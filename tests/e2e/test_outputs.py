"""Nothing lost, nothing crossed: output folders, ``recover`` targets, limits, full disks.

Each destructive case of issue 11 is tried on throwaway folders holding files that must
survive; the test compares every file's bytes before and after. The commands run as a user
runs them (``scripts/coop ...`` in a subprocess) and must answer with one line, no traceback.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from coop_tools import bag, outdir
from coop_tools.isolation import domain_nodes
from coop_tools.workspace import ROOT, coop_environment

COOP = ROOT / "scripts" / "coop"
DEADLINE_S = 240.0
SIM_S = "0.3"


def _coop(*args: str, cwd: Path = ROOT) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, str(COOP), *args],
        capture_output=True,
        text=True,
        timeout=DEADLINE_S,
        check=False,
        cwd=cwd,
    )


def _snapshot(root: Path) -> dict[str, str]:
    """relative path -> sha256 of every file (and '<dir>' for folders) under ``root``."""
    out = {}
    for p in sorted(root.rglob("*")):
        rel = str(p.relative_to(root))
        out[rel] = "<dir>" if p.is_dir() else hashlib.sha256(p.read_bytes()).hexdigest()
    return out


def _one_line_error(r: subprocess.CompletedProcess[str], code: int, *needles: str) -> str:
    text = r.stdout + r.stderr
    assert r.returncode == code, text
    assert "Traceback" not in text, text
    errors = [line for line in r.stderr.splitlines() if "error:" in line]
    assert len(errors) == 1, text
    for needle in needles:
        assert needle in errors[0], text
    return errors[0]


@pytest.fixture(scope="module")
def sim_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """One embedded run folder (bag, metrics, marker) that the tests copy."""
    out = tmp_path_factory.mktemp("sim") / "run"
    r = _coop("sim", "--duration", SIM_S, "--out", str(out), "--no-report")
    assert r.returncode == 0, r.stdout + r.stderr
    return out


@pytest.fixture
def run_dir(sim_run: Path, tmp_path: Path) -> Path:
    """A copy of the run folder with the user's own notes in it (they must survive)."""
    run = tmp_path / "RUN"
    shutil.copytree(sim_run, run)
    (run / "notes.txt").write_text("my notes, not yours\n")
    return run


# ----------------------------------------------------------------------- recover targets


@pytest.mark.e2e
def test_recover_into_the_run_folder_is_refused_and_nothing_is_lost(run_dir: Path) -> None:
    before = _snapshot(run_dir)
    r = _coop("recover", str(run_dir / "bag"), "--out", str(run_dir))
    _one_line_error(r, 2, "holds the input")
    r = _coop("recover", str(run_dir / "bag"), "--out", str(run_dir), "--force")
    _one_line_error(r, 2, "holds the input")
    assert _snapshot(run_dir) == before


@pytest.mark.e2e
def test_recover_onto_its_own_source_is_refused(run_dir: Path) -> None:
    before = _snapshot(run_dir)
    (mcap,) = (run_dir / "bag").glob("*.mcap")
    _one_line_error(_coop("recover", str(mcap), "--out", str(run_dir / "bag")), 2, "input")
    _one_line_error(_coop("recover", str(run_dir / "bag"), "--out", str(run_dir / "bag")), 2)
    inside = run_dir / "bag" / "sub"
    _one_line_error(_coop("recover", str(run_dir / "bag"), "--out", str(inside)), 2, "inside")
    # The same folder spelled another way (a symbolic link) is the same folder.
    link = run_dir.parent / "alias"
    link.symlink_to(run_dir, target_is_directory=True)
    _one_line_error(_coop("recover", str(run_dir / "bag"), "--out", str(link)), 2, "holds")
    assert _snapshot(run_dir) == before


@pytest.mark.e2e
def test_recover_into_a_folder_of_the_user_is_refused_even_with_force(
    run_dir: Path, tmp_path: Path
) -> None:
    mine = tmp_path / "thesis"
    (mine / "chapter1").mkdir(parents=True)
    (mine / "chapter1" / "draft.tex").write_text("\\section{Intro}\n")
    (mine / "data.csv").write_text("1,2,3\n")
    before = _snapshot(mine)
    _one_line_error(_coop("recover", str(run_dir / "bag"), "--out", str(mine)), 2, str(mine))
    _one_line_error(
        _coop("recover", str(run_dir / "bag"), "--out", str(mine), "--force"), 2, "more than a bag"
    )
    assert _snapshot(mine) == before


@pytest.mark.e2e
def test_recover_replaces_only_its_own_bag_and_force_only_a_bag(
    run_dir: Path, tmp_path: Path
) -> None:
    target = tmp_path / "recovered"
    for _ in range(2):  # the second time, the target is a bag recover wrote: replaced
        r = _coop("recover", str(run_dir / "bag"), "--out", str(target))
        assert r.returncode == 0, r.stdout + r.stderr
    assert bag.read_bag(target).n_steps == bag.read_bag(run_dir / "bag").n_steps
    other = tmp_path / "other_bag"
    shutil.copytree(run_dir / "bag", other)  # a bag, but not one recover wrote
    _one_line_error(_coop("recover", str(run_dir / "bag"), "--out", str(other)), 2, "--force")
    r = _coop("recover", str(run_dir / "bag"), "--out", str(other), "--force")
    assert r.returncode == 0, r.stdout + r.stderr


# ------------------------------------------------------------------------ output folders


@pytest.mark.e2e
def test_sim_refuses_a_folder_it_did_not_make_and_force_keeps_the_rest(tmp_path: Path) -> None:
    mine = tmp_path / "results"
    (mine / "bag").mkdir(parents=True)
    (mine / "bag" / "field_data.mcap").write_bytes(b"not ours")
    (mine / "paper.pdf").write_bytes(b"%PDF-1.4")
    before = _snapshot(mine)
    r = _coop("sim", "--duration", SIM_S, "--out", str(mine), "--no-report")
    _one_line_error(r, 2, str(mine), "--force")
    assert _snapshot(mine) == before
    r = _coop("sim", "--duration", SIM_S, "--out", str(mine), "--no-report", "--force")
    assert r.returncode == 0, r.stdout + r.stderr
    assert (mine / "paper.pdf").read_bytes() == b"%PDF-1.4"  # only our entries were replaced
    assert bag.read_bag(mine / "bag").n_steps == round(float(SIM_S) * 1000)
    # Now the folder is ours: a rerun needs no --force, and the user's file stays.
    r = _coop("sim", "--duration", SIM_S, "--out", str(mine), "--no-report")
    assert r.returncode == 0, r.stdout + r.stderr
    assert (mine / "paper.pdf").read_bytes() == b"%PDF-1.4"


@pytest.mark.e2e
def test_a_second_writer_is_refused_by_name(tmp_path: Path) -> None:
    out = tmp_path / "busy"
    with outdir.claim(out, command="test holder", run_id="t"):
        (out / "bag").mkdir()
        (out / "bag" / "live.mcap").write_bytes(b"being written")
        for cmd in (["sim"], ["run"]):
            r = _coop(*cmd, "--duration", SIM_S, "--out", str(out), "--no-report")
            _one_line_error(r, 2, "in use by pid", str(os.getpid()), "test holder")
        assert (out / "bag" / "live.mcap").read_bytes() == b"being written"
    # The lock went with its holder.
    r = _coop("sim", "--duration", SIM_S, "--out", str(out), "--no-report")
    assert r.returncode == 0, r.stdout + r.stderr


@pytest.mark.e2e
def test_default_folders_are_unique_and_latest_points_at_the_newest(tmp_path: Path) -> None:
    for _ in range(2):
        r = _coop("sim", "--duration", "0.05", "--no-report", cwd=tmp_path)
        assert r.returncode == 0, r.stdout + r.stderr
    runs = sorted(p for p in (tmp_path / "runs").iterdir() if not p.is_symlink())
    assert len(runs) == 2, runs
    assert all(p.name.startswith("sim-paper-paper-") for p in runs)
    latest = tmp_path / "runs" / "sim-paper-paper-latest"
    assert latest.is_symlink()
    newest = max(runs, key=lambda p: (p / outdir.MARKER).stat().st_mtime_ns)
    assert latest.resolve() == newest.resolve()
    for p in runs:  # each run kept its own bag
        assert bag.read_bag(p / "bag").n_steps == 50


@pytest.mark.e2e
@pytest.mark.parametrize("command", ["sim", "run", "analyze"])
def test_out_at_a_file_or_under_proc_is_one_line(
    command: str, tmp_path: Path, sim_run: Path
) -> None:
    a_file = tmp_path / "a_file"
    a_file.write_text("keep me\n")
    head = ["analyze", str(sim_run / "bag")] if command == "analyze" else [command]
    opts = [] if command == "analyze" else ["--duration", SIM_S, "--no-report"]
    _one_line_error(_coop(*head, *opts, "--out", str(a_file)), 2, str(a_file))
    assert a_file.read_text() == "keep me\n"
    _one_line_error(_coop(*head, *opts, "--out", "/proc/coop_out"), 2, "/proc")


@pytest.mark.e2e
@pytest.mark.parametrize("command", ["sim", "run"])
def test_duration_below_one_step_is_refused(command: str, tmp_path: Path) -> None:
    r = _coop(command, "--duration", "0.0004", "--out", str(tmp_path / "x"), "--no-report")
    _one_line_error(r, 2, "shorter than one control step", "dt = 0.001 s")
    assert not (tmp_path / "x").exists()  # nothing was started or created


@pytest.mark.e2e
def test_a_run_beyond_the_free_disk_is_refused_before_it_starts(tmp_path: Path) -> None:
    with _small_disk(tmp_path / "mnt", "2m") as mnt:
        for command in ("sim", "run"):
            r = _coop(command, "--duration", "600", "--out", str(mnt / "run"), "--no-report")
            _one_line_error(r, 2, "needs about", "free under", "--ignore-limits")
            assert not (mnt / "run").exists()


@pytest.mark.e2e
def test_disk_full_in_sim_is_one_line_and_the_written_part_recovers(tmp_path: Path) -> None:
    with _small_disk(tmp_path / "mnt", "3m") as mnt:
        out = mnt / "run"
        r = _coop("sim", "--duration", "20", "--out", str(out), "--no-report", "--ignore-limits")
        line = _one_line_error(r, 1, "disk full", str(out / "bag"), "scripts/coop recover")
        assert "steps" in line
        rec = _coop("recover", str(out / "bag"), "--out", str(tmp_path / "recovered"))
        assert rec.returncode == 0, rec.stdout + rec.stderr
        assert bag.read_bag(tmp_path / "recovered").n_steps > 100


@pytest.mark.e2e
def test_disk_full_in_run_names_the_recorder_and_the_bag(tmp_path: Path) -> None:
    with _small_disk(tmp_path / "mnt", "2m") as mnt:
        out = mnt / "run"
        r = _coop("run", "--duration", "20", "--out", str(out), "--no-report", "--ignore-limits")
        text = r.stdout + r.stderr
        assert r.returncode == 1, text
        assert "Traceback" not in text, text
        assert f"FAILED: disk full under {out}" in text, text
        assert f"scripts/coop recover {out / 'bag'}" in text, text


class _small_disk:
    """A tmpfs of ``size`` mounted at ``where`` (root), unmounted in every exit path."""

    def __init__(self, where: Path, size: str) -> None:
        if os.geteuid() != 0:
            pytest.skip("needs root to mount a small tmpfs (CI runs as root)")
        self.where, self.size = where, size

    def __enter__(self) -> Path:
        self.where.mkdir(parents=True)
        subprocess.run(
            ["mount", "-t", "tmpfs", "-o", f"size={self.size}", "tmpfs", str(self.where)],
            check=True,
            timeout=30,
        )
        return self.where

    def __exit__(self, *_exc: object) -> None:
        subprocess.run(["umount", "-l", str(self.where)], check=False, timeout=30)


# ------------------------------------------------------------------ unreadable bags named


@pytest.fixture
def cut_bag(run_dir: Path) -> Iterator[Path]:
    """The run's bag as a killed recorder leaves it: no metadata.yaml, the mcap cut short."""
    b = run_dir / "bag"
    (b / "metadata.yaml").unlink()
    (mcap,) = b.glob("*.mcap")
    data = mcap.read_bytes()
    mcap.write_bytes(data[: len(data) * 2 // 3])
    yield b


@pytest.mark.e2e
def test_analyze_and_replay_of_a_cut_bag_suggest_recover(cut_bag: Path, tmp_path: Path) -> None:
    line = _one_line_error(_coop("analyze", str(cut_bag), "--out", str(tmp_path / "a")), 2)
    assert f"scripts/coop recover {cut_bag}" in line
    line = _one_line_error(_coop("replay", str(cut_bag), "--rate", "0"), 2)
    assert f"scripts/coop recover {cut_bag}" in line
    empty = tmp_path / "empty_bag"
    empty.mkdir()
    _one_line_error(_coop("replay", str(empty), "--rate", "0"), 2, str(empty))
    r = _coop("recover", str(cut_bag), "--out", str(tmp_path / "rec"))
    assert r.returncode == 0, r.stdout + r.stderr
    assert bag.read_bag(tmp_path / "rec").n_steps > 0


# ------------------------------------------------------------------------- shared domain


@pytest.mark.e2e
def test_a_domain_in_use_is_named_before_anything_starts(tmp_path: Path) -> None:
    env = coop_environment()
    probe = subprocess.Popen(
        [sys.executable, str(ROOT / "tests" / "ros" / "echo_probe.py"), "--max-s", "60"],
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        # the observer must be in the graph before the run looks (its start-up takes a while)
        deadline = time.monotonic() + 60.0
        while "observer" not in domain_nodes(int(env["ROS_DOMAIN_ID"]), look_s=2.0):
            assert probe.poll() is None, "the observer process ended"
            assert time.monotonic() < deadline, "the observer never joined the graph"
        r = _coop("run", "--duration", SIM_S, "--out", str(tmp_path / "x"), "--no-report")
        _one_line_error(
            r,
            1,
            f"another run is using ROS_DOMAIN_ID {env['ROS_DOMAIN_ID']}",
            "node observer",
        )
        assert not (tmp_path / "x").exists()
    finally:
        probe.terminate()
        try:
            probe.wait(timeout=10)
        except subprocess.TimeoutExpired:
            probe.kill()
            probe.wait(timeout=10)
