"""The project's Fast DDS profiles (``scripts/coop_tools/fastdds_profiles.xml``): every process
the project starts gets them, a user's own file wins, and Fast DDS loads ours without an error.

The oracle for "loads" is Fast DDS's own XML parser: it names every element it does not know
(``XMLPARSER Error``), which the control with a misspelled element shows."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest
from coop_tools.workspace import FASTDDS_PROFILES, FASTDDS_PROFILES_ENV, coop_environment

#: A node with a reliable publisher: the writer whose default profile the file sets.
PROBE = """
import rclpy
from rclpy.qos import QoSProfile, ReliabilityPolicy
from std_msgs.msg import String
rclpy.init()
node = rclpy.create_node("coop_profile_probe")
qos = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE)
node.create_publisher(String, "coop_profile_probe", qos)
node.destroy_node()
rclpy.shutdown()
print("probe done")
"""


def _probe(profiles: Path) -> str:
    env = coop_environment({**os.environ, FASTDDS_PROFILES_ENV: str(profiles)})
    out = subprocess.run(
        [sys.executable, "-c", PROBE], env=env, capture_output=True, text=True, timeout=120
    )
    text = re.sub(r"\x1b\[[0-9;]*m", "", out.stdout + out.stderr)
    assert out.returncode == 0 and "probe done" in text, text
    return text


def test_every_process_gets_the_profiles_unless_it_names_its_own(tmp_path: Path) -> None:
    base = {k: v for k, v in os.environ.items() if k != FASTDDS_PROFILES_ENV}
    assert coop_environment(base)[FASTDDS_PROFILES_ENV] == str(FASTDDS_PROFILES)
    assert FASTDDS_PROFILES.is_file()
    own = tmp_path / "mine.xml"
    assert coop_environment({**base, FASTDDS_PROFILES_ENV: str(own)})[FASTDDS_PROFILES_ENV] == str(
        own
    )


@pytest.mark.ros
def test_fast_dds_loads_the_profiles_without_an_error(tmp_path: Path) -> None:
    assert "XMLPARSER" not in _probe(FASTDDS_PROFILES)
    # Control: the same file with one element misspelled is refused, by name.
    bad = tmp_path / "bad.xml"
    bad.write_text(FASTDDS_PROFILES.read_text().replace("heartbeatPeriod", "heartbeatPeriodX"))
    said = _probe(bad)
    assert "XMLPARSER Error" in said and "heartbeatPeriodX" in said, said
