"""Bounded stop of a helper process started by a ROS test."""

from __future__ import annotations

import subprocess


def stop(proc: subprocess.Popen[str], *, timeout_s: float = 10.0) -> None:
    """SIGTERM, wait up to ``timeout_s``, then SIGKILL and wait again (never unbounded)."""
    proc.terminate()
    try:
        proc.wait(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait(timeout=10)
