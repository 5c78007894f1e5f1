"""The run's progress display: the line it prints and the rate it reads from the recorder."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from coop_tools.progress import LINE_EVERY_S, READ_EVERY_S, RunProgress, format_progress


@pytest.mark.unit
def test_progress_line_says_steps_sim_time_rate_and_time_left() -> None:
    line = format_progress(4000, 20000, 4.0, 1e-3, 160.0)
    assert line == (
        "step 4000 of 20000 (t = 4.000 of 20.000 s), 160 steps/s, real-time factor 0.16, "
        "about 1 min 40 s left"
    )
    assert format_progress(10, 100, 0.01, 1e-3, None) == "step 10 of 100 (t = 0.010 of 0.100 s)"


@pytest.mark.unit
def test_run_progress_reads_the_recorders_file_and_prints_a_line_every_few_seconds(
    tmp_path: Path,
) -> None:
    path = tmp_path / "progress.json"
    now = [0.0]
    lines: list[str] = []
    shown = RunProgress(path, 1000, 1e-3, echo=lines.append, tty=False, clock=lambda: now[0])
    now[0] = 1.0
    shown.update()  # no file yet: nothing, no error
    assert shown.steps == 0 and not lines
    path.write_text(json.dumps({"steps": 100, "t_s": 0.099}))
    shown.update()  # read at most every READ_EVERY_S: not yet
    assert shown.steps == 0
    now[0] += READ_EVERY_S
    shown.update()
    assert shown.steps == 100 and not lines  # first sight: no rate, too early for a line
    path.write_text(json.dumps({"steps": 300, "t_s": 0.299}))
    now[0] = 1.0 + LINE_EVERY_S
    shown.update()
    rate = 200 / (LINE_EVERY_S - READ_EVERY_S)  # since the steps were first seen
    assert shown.rate() == pytest.approx(rate)
    assert lines == ["coop run: " + format_progress(300, 1000, 0.299, 1e-3, rate)], lines
    now[0] += 1.0
    shown.update()  # within LINE_EVERY_S of the last line: no new line
    assert len(lines) == 1
    assert shown.rate() == pytest.approx(rate)  # no new steps: the rate is not diluted
    shown.close()
