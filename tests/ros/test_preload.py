"""The preload server (``coop_tools.preload``): a process forked from it is what
``python -m MODULE ARGS`` would have been, and its end reaches the launcher's handle as
:class:`subprocess.Popen` reports it.

The oracle for each property is the operating system's own view of the child (``/proc``, its
session, its descriptors) and what the child itself writes, never the server's word. A probe
module on the server's path reports what it sees; the server imports it only in the child (it is
not one of the preloaded modules), exactly as it runs a node module.
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from coop_tools import preload
from coop_tools.launcher import PRELOADED
from coop_tools.workspace import ROOT, coop_environment

PROBE = """
import json, os, sys, time
from pathlib import Path
me = os.getpid()
seen = {
    "argv": sys.argv[1:],
    "name": __name__,
    "cwd": os.getcwd(),
    "only_in_request": os.environ.get("COOP_PRELOAD_PROBE"),
    "dropped": os.environ.get("COOP_PRELOAD_DROPPED"),
    "cmdline": Path(f"/proc/{me}/cmdline").read_bytes().rstrip(b"\\0").decode(),
    "session_leader": os.getsid(0) == me and os.getpgid(0) == me,
    "stdin": os.readlink("/proc/self/fd/0"),
    "rclpy_loaded": "rclpy" in sys.modules,
    "environ_block": Path(f"/proc/{me}/environ").read_bytes().decode(errors="replace"),
}
Path(sys.argv[1]).write_text(json.dumps(seen))
print("probe on stdout", flush=True)
print("probe on stderr", file=sys.stderr, flush=True)
what = sys.argv[2]
if what == "sleep":
    time.sleep(60)
elif what == "raise":
    raise RuntimeError("probe failed on purpose")
else:
    os._exit(int(what))
"""


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory):  # type: ignore[no-untyped-def]
    """One server for the tests of this module (its start is the slow part); a test that
    kills it starts its own."""
    mods = tmp_path_factory.mktemp("mods")
    (mods / "coop_preload_probe.py").write_text(PROBE)
    # Something that prints on the server's stdout, its replies' channel, before its main()
    # takes that over (as a site hook or a library's debug output can): the launcher's end
    # relays the line instead of failing to parse it.
    (mods / "sitecustomize.py").write_text("print('noise before main', flush=True)\n")
    env = coop_environment()
    env["PYTHONPATH"] = f"{mods}{os.pathsep}{env['PYTHONPATH']}"
    env["COOP_PRELOAD_DROPPED"] = "server's only"
    srv = preload.Preload.start(sys.executable, env, ROOT, PRELOADED)
    relayed = io.StringIO()
    with contextlib.redirect_stderr(relayed):
        srv.wait_ready()
    yield srv, env, relayed.getvalue()
    srv.close()


def _spawn(srv: preload.Preload, env: dict[str, str], tmp_path: Path, what: str, name: str):  # type: ignore[no-untyped-def]
    run_env = {k: v for k, v in env.items() if k != "COOP_PRELOAD_DROPPED"}
    run_env["COOP_PRELOAD_PROBE"] = "the run's"
    argv = [sys.executable, "-m", "coop_preload_probe", str(tmp_path / f"{name}.json"), what]
    (tmp_path / f"{name}.log").write_bytes(b"")
    work = tmp_path / "work"
    work.mkdir(exist_ok=True)
    ch = srv.spawn(argv, env=run_env, cwd=work, log=tmp_path / f"{name}.log")
    return ch, argv


def _seen(path: Path, deadline_s: float = 30.0) -> dict[str, object]:
    end = time.monotonic() + deadline_s
    while time.monotonic() < end:
        if path.exists() and path.read_text():
            return dict(json.loads(path.read_text()))
        time.sleep(0.05)
    raise AssertionError(f"the probe wrote nothing to {path} in {deadline_s} s")


@pytest.mark.ros
def test_a_forked_process_is_what_python_m_would_be(server, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    srv, env, _ = server
    ch, argv = _spawn(srv, env, tmp_path, "7", "a")
    assert ch.wait(timeout=30) == 7
    seen = _seen(tmp_path / "a.json")
    assert seen["argv"] == argv[3:]
    assert seen["name"] == "__main__"
    assert seen["cwd"] == str(tmp_path / "work")
    assert seen["only_in_request"] == "the run's"
    assert seen["dropped"] is None  # the run's environment replaces the server's
    assert seen["cmdline"] == " ".join(argv)  # what ps and the tests' /proc readers see
    assert seen["session_leader"] is True
    assert seen["stdin"] == "/dev/null"
    assert seen["rclpy_loaded"] is True  # the point of it: the server imported it
    # What /proc/PID/environ shows is the server's start block, intact (the title did not
    # take its room): the e2e tests find their processes by a variable there.
    assert "COOP_PRELOAD_DROPPED=server's only" in str(seen["environ_block"])
    log = (tmp_path / "a.log").read_text()
    assert "probe on stdout" in log and "probe on stderr" in log


@pytest.mark.ros
def test_exit_codes_reach_the_handle_as_popen_reports_them(server, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    srv, env, _ = server
    raised, _ = _spawn(srv, env, tmp_path, "raise", "r")
    assert raised.wait(timeout=30) == 1
    assert "RuntimeError: probe failed on purpose" in (tmp_path / "r.log").read_text()
    sleeper, _ = _spawn(srv, env, tmp_path, "sleep", "s")
    _seen(tmp_path / "s.json")
    assert sleeper.poll() is None
    with pytest.raises(subprocess.TimeoutExpired):
        sleeper.wait(timeout=0.2)
    os.killpg(sleeper.pid, signal.SIGKILL)  # as the launcher stops a process group
    assert sleeper.wait(timeout=30) == -signal.SIGKILL
    zero, _ = _spawn(srv, env, tmp_path, "0", "z")
    assert zero.wait(timeout=30) == 0


@pytest.mark.ros
def test_a_child_ends_with_the_server(server, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    _, env, _ = server
    srv = preload.Preload.start(sys.executable, env, ROOT, PRELOADED)  # its own: this test kills it
    srv.wait_ready()
    sleeper, _ = _spawn(srv, env, tmp_path, "sleep", "s")
    _seen(tmp_path / "s.json")
    os.kill(srv.proc.pid, signal.SIGKILL)
    # Nobody reaps it for us now: the handle learns it is gone and by what signal.
    assert sleeper.wait(timeout=30) == -signal.SIGTERM
    with pytest.raises(OSError):
        os.kill(sleeper.pid, 0)
    srv.close()


@pytest.mark.ros
def test_a_server_that_cannot_preload_names_why(tmp_path: Path) -> None:
    env = coop_environment()
    env["PYTHONPATH"] = str(ROOT / "scripts")  # the server starts; the nodes do not import
    srv = preload.Preload.start(sys.executable, env, ROOT, PRELOADED)
    try:
        with pytest.raises(preload.PreloadError, match="No module named"):
            srv.wait_ready(deadline_s=60)
    finally:
        srv.close()


@pytest.mark.ros
def test_a_line_printed_on_the_servers_stdout_is_relayed_not_parsed(server) -> None:  # type: ignore[no-untyped-def]
    """The fixture's server printed a line on its stdout before its main() ran (a
    sitecustomize): it became ready all the same, and the line came out named."""
    _, _, relayed = server
    assert "coop run: preload server: noise before main" in relayed.splitlines()
