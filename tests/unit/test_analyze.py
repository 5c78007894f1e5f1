"""Figures, report and the ``scripts/coop analyze`` CLI on synthetic bags of both storage kinds."""

from __future__ import annotations

import dataclasses
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from coop_tools import analyze
from coop_tools.bag import read_bag, write_bag
from coop_tools.figures import CAPTIONS, caption, make_figures
from coop_tools.metrics import compute_metrics
from coop_tools.report import write_report
from rosbags.rosbag2 import Reader, Writer

from coop_stewart_sim import topics as tp

from .synthetic_series import make_series

pytestmark = pytest.mark.unit

ROOT = Path(__file__).resolve().parents[2]
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
N_STEPS = 150


@pytest.fixture(scope="module")
def bags(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("runs")
    a = make_series(N_STEPS, 2, dt_s=0.02)
    b = make_series(N_STEPS, 2, dt_s=0.02, seed=5, law="distributed")
    return {
        "mcap": write_bag(a, root / "a" / "bag", storage="mcap"),
        "sqlite3": write_bag(b, root / "b" / "bag", storage="sqlite3"),
    }


def _check_pngs(paths: list[Path], out: Path) -> None:
    assert [p.stem for p in paths] == list(CAPTIONS)  # every figure, in caption order
    for p in paths:
        assert p.parent == out
        data = p.read_bytes()
        assert data.startswith(PNG_MAGIC) and len(data) > 10_000, p
        assert caption(p) == CAPTIONS[p.stem]


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_figures_from_each_storage_plugin(
    tmp_path: Path, bags: dict[str, Path], storage: str
) -> None:
    paths = make_figures(read_bag(bags[storage]), tmp_path)
    _check_pngs(paths, tmp_path)


def test_figures_three_platforms_and_comparison(tmp_path: Path) -> None:
    three = make_series(80, 3, dt_s=0.02)
    other = make_series(80, 3, dt_s=0.02, seed=9, law="distributed")
    _check_pngs(make_figures(three, tmp_path / "c", compare=other), tmp_path / "c")
    for n, stem in ((2, "fig2_object_x"), (5, "fig5_euler_zyx"), (7, "fig7_leg_forces_platform2")):
        assert CAPTIONS[stem].startswith(f"Fig. {n}:")


def test_figures_drawn_by_worker_processes_are_the_ones_drawn_here(tmp_path: Path) -> None:
    a = make_series(N_STEPS, 2, dt_s=0.02)
    b = make_series(N_STEPS, 2, dt_s=0.02, seed=5, law="distributed")
    here = make_figures(a, tmp_path / "here", compare=b, workers=1)
    forked = make_figures(a, tmp_path / "forked", compare=b, workers=3)
    _check_pngs(forked, tmp_path / "forked")
    assert [p.name for p in forked] == [p.name for p in here]
    for f, h in zip(forked, here, strict=True):
        assert f.read_bytes() == h.read_bytes(), f.name


def test_a_figure_that_fails_in_a_worker_is_raised_here(tmp_path: Path) -> None:
    good = make_series(N_STEPS, 2, dt_s=0.02)
    broken = dataclasses.replace(good, p_W=good.p_W[:, :2])  # no z: Fig. 4 cannot be drawn
    with pytest.raises(IndexError):
        make_figures(broken, tmp_path / "broken", workers=2)


def test_report_needs_one_metrics_dict_per_run(tmp_path: Path) -> None:
    a = make_series(10, 2)
    with pytest.raises(ValueError, match="1 or 2 runs"):
        write_report([a, a], [compute_metrics(a)], [], tmp_path)


def test_analyze_one_bag_default_out_dir(
    bags: dict[str, Path], capsys: pytest.CaptureFixture[str]
) -> None:
    assert analyze.main([str(bags["mcap"])]) == 0
    out = bags["mcap"].parent / "analysis"
    assert out == analyze.default_out_dir(bags["mcap"])
    metrics = json.loads((out / "metrics.json").read_text())
    want = json.loads(json.dumps(compute_metrics(read_bag(bags["mcap"]))))
    assert metrics == want
    assert not (out / "metrics_b.json").exists()
    assert (out / "report.md").is_file() and (out / "report.html").is_file()
    assert len(list(out.glob("*.png"))) == len(CAPTIONS)
    printed = capsys.readouterr().out
    assert str(out / "metrics.json") in printed and str(out / "report.html") in printed


def test_analyze_two_bags(tmp_path: Path, bags: dict[str, Path]) -> None:
    assert analyze.main([str(bags["mcap"]), str(bags["sqlite3"]), "--out", str(tmp_path)]) == 0
    a = json.loads((tmp_path / "metrics.json").read_text())
    b = json.loads((tmp_path / "metrics_b.json").read_text())
    assert (a["law"], b["law"]) == ("paper", "distributed")
    md = (tmp_path / "report.md").read_text()
    html = (tmp_path / "report.html").read_text()
    for text in (md, html):
        assert "synthetic / paper" in text and "synthetic / distributed" in text
    # the full metric table comes grouped by topic, after the verdict
    assert "### tracking" in md and "| pos_err_final_m |" in md
    assert md.index("## Verdict") < md.index("## All metrics")
    assert "(fig2_object_x.png)" in md
    # self-contained: every figure embedded, nothing linked
    assert html.count('src="data:image/png;base64,') == len(CAPTIONS)
    assert ".png" not in html


def _one_line_error(capsys: pytest.CaptureFixture[str]) -> str:
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "Traceback" not in err
    return err


def test_analyze_missing_bag_exits_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    missing = tmp_path / "no_such_bag"
    assert analyze.main([str(missing), "--out", str(tmp_path / "out")]) == 2
    assert str(missing) in _one_line_error(capsys)
    assert not (tmp_path / "out").exists()


def test_analyze_not_a_bag_exits_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    (tmp_path / "empty").mkdir()
    assert analyze.main([str(tmp_path / "empty")]) == 2
    assert str(tmp_path / "empty") in _one_line_error(capsys)


def test_analyze_missing_topic_exits_2(
    tmp_path: Path, bags: dict[str, Path], capsys: pytest.CaptureFixture[str]
) -> None:
    dst = tmp_path / "bag"
    with Reader(bags["mcap"]) as reader, Writer(dst, version=9) as writer:
        conns = {
            c.id: writer.add_connection(c.topic, c.msgtype, msgdef=c.msgdef.data, rihs01=c.digest)
            for c in reader.connections
            if c.topic != tp.POSITION_STATE
        }
        for c, ts, raw in reader.messages(
            connections=[c for c in reader.connections if c.id in conns]
        ):
            writer.write(conns[c.id], ts, raw)
    assert analyze.main([str(dst)]) == 2
    assert tp.POSITION_STATE in _one_line_error(capsys)


def test_analyze_usage_error_exits_2(capsys: pytest.CaptureFixture[str]) -> None:
    assert analyze.main([]) == 2
    assert "usage: scripts/coop analyze" in capsys.readouterr().err


def test_analyze_as_a_module_subprocess(tmp_path: Path) -> None:
    env = {
        **os.environ,
        "PYTHONPATH": os.pathsep.join([str(ROOT / "scripts"), str(ROOT / "src/coop_stewart_sim")]),
    }
    missing = tmp_path / "gone"
    out = subprocess.run(
        [sys.executable, "-m", "coop_tools.analyze", str(missing)],
        capture_output=True,
        text=True,
        env=env,
        timeout=120,
        check=False,
    )
    assert out.returncode == 2
    assert out.stderr.strip() == f"scripts/coop analyze: error: bag not found: {missing}"
    assert out.stdout == ""
