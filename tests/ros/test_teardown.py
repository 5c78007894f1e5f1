"""A process whose work is done never hangs in its ROS teardown: the teardown has a deadline.

Once in many CI runs a node printed FINISHED and then never returned from destroying its node
and shutting rclpy down; the launcher waited for it until its own deadline. The hangs are
simulated here in a child process, both kinds: one that lets the interpreter run (a blocking
call that releases the GIL) and one that holds it (a C call through ``ctypes.PyDLL``).
A node's executor and context are torn down under that deadline too, not left to the
interpreter when ``main()`` returns (where it was seen again, in the two-host test).
"""

from __future__ import annotations

import subprocess
import sys
import time

import pytest
from coop_tools.workspace import coop_environment

CHILD = """
import ctypes, sys, time
from coop_stewart_sim.nodes import lockstep
lockstep.TEARDOWN_HARD_S = 0.5  # the stacks at 1.5 s, the native exit at 2 s
kind = sys.argv[1]
with lockstep.teardown_deadline("platform9", lambda: 4, timeout_s=1.0):
    if kind == "sleep":
        time.sleep(60)                      # releases the interpreter
    elif kind == "held":
        ctypes.PyDLL(None).sleep(60)        # a C call that keeps the GIL
print("teardown returned", flush=True)
time.sleep(3)                               # the deadlines were disarmed: nothing ends us here
print("still alive", flush=True)
"""


#: A node's main() whose work is done at once, with an executor whose destructor hangs.
NODE_CHILD = """
import time
from coop_stewart_sim.nodes import lockstep

class Node:
    label, outcome, exit_code = "platform9", "FINISHED", 0
    def flush(self): pass
    def destroy_node(self): print("node destroyed", flush=True)

class Executor:
    def add_node(self, node): pass
    def shutdown(self, timeout_sec=None): print("executor shut down", flush=True)
    def __del__(self): time.sleep(60)

lockstep.make_executor = Executor
lockstep.TEARDOWN_TIMEOUT_S = 1.0
lockstep.exit_process(lockstep.main_of(Node, "platform9", []))
"""


def _child(kind: str) -> tuple[subprocess.CompletedProcess[str], float]:
    t0 = time.monotonic()
    res = subprocess.run(
        [sys.executable, "-c", NODE_CHILD if kind == "node" else CHILD, kind],
        capture_output=True,
        text=True,
        env=coop_environment(),
        timeout=60,
    )
    return res, time.monotonic() - t0


@pytest.mark.ros
def test_a_teardown_that_hangs_ends_with_the_outcome_already_reached() -> None:
    res, took = _child("sleep")
    assert res.returncode == 4, res.stderr
    assert "coop platform9: the ROS teardown" in res.stderr
    assert "did not end within 1 s; exiting with code 4" in res.stderr
    assert "teardown returned" not in res.stdout
    assert took < 30


@pytest.mark.ros
def test_a_teardown_that_holds_the_interpreter_is_ended_with_its_stacks_and_outcome() -> None:
    """Seen in a bench run: a node that had FINISHED hung in Fast DDS' destruction of an event
    handler, holding the interpreter; it exited 1 and failed a run whose work was done."""
    res, took = _child("held")
    assert res.returncode == 4, res.stderr  # the outcome, from a thread outside Python
    assert "Timeout (0:00:01" in res.stderr  # faulthandler's dump of the threads' stacks
    assert "teardown_deadline" in res.stderr or "<string>" in res.stderr
    assert "teardown returned" not in res.stdout
    assert took < 30


@pytest.mark.ros
def test_a_teardown_that_ends_cancels_the_deadline() -> None:
    res, _ = _child("none")
    assert res.returncode == 0, res.stderr
    assert res.stdout.split() == ["teardown", "returned", "still", "alive"]
    assert "ROS teardown" not in res.stderr


@pytest.mark.ros
def test_a_node_whose_executor_hangs_when_released_exits_with_its_outcome() -> None:
    """The executor's destructor runs under the deadline: dropped by main_of, not at its return."""
    res, took = _child("node")
    assert res.returncode == 0, res.stderr
    assert res.stdout.split("\n")[:2] == ["node destroyed", "executor shut down"]
    assert "coop platform9: FINISHED; cpu" in res.stderr
    assert "did not end within 1 s; exiting with code 0" in res.stderr
    assert took < 30
