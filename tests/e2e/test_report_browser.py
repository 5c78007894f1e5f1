"""report.html as a person sees it: rendered by headless Chromium, screenshot taken.

A run's report (``scripts/coop sim`` then ``scripts/coop analyze``, animation included) is
opened in Debian's ``chromium-headless-shell`` (``.ci/run`` installs it). The test fails on an
image that does not load, a console message or script error, an empty page or a blank
screenshot. A page with a broken image and a console error must fail the same checks (the
checks can fail). Chromium runs with networking disabled and every host unresolvable; the page
is a local file with its images embedded.
"""

from __future__ import annotations

import html
import json
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from coop_tools import analyze, sim
from PIL import Image

CHROMIUM = "chromium-headless-shell"
DEADLINE_S = 120.0
WINDOW = (1100, 1600)
#: Injected (into a copy) before anything else: records errors, then checks every image.
CHECKER = """<script>
window.__coop = {errors: []};
window.addEventListener('error', function (e) {
  var t = e.target;
  window.__coop.errors.push(
    t && t.tagName ? 'resource ' + t.tagName + ' failed' : String(e.message));
}, true);
console.error = function () {
  window.__coop.errors.push('console.error: ' + [].join.call(arguments, ' '));
};
window.addEventListener('load', function () {
  var imgs = [].slice.call(document.images);
  var broken = imgs.filter(function (i) { return !(i.complete && i.naturalWidth > 0); })
                   .map(function (i) { return (i.alt || i.src).slice(0, 80); });
  var out = {images: imgs.length, broken: broken, errors: window.__coop.errors,
             text: document.body ? document.body.innerText.length : 0,
             height: document.documentElement.scrollHeight};
  var pre = document.createElement('pre');
  pre.id = 'coop-check';
  pre.textContent = JSON.stringify(out);
  document.body.appendChild(pre);
});
</script>"""


def _chromium() -> str:
    exe = shutil.which(CHROMIUM)
    assert exe, f"{CHROMIUM} not found: apt-get install {CHROMIUM} (.ci/run installs it)"
    return exe


def _run(page: Path, tmp: Path, *extra: str) -> subprocess.CompletedProcess[str]:
    cmd = [
        _chromium(),
        "--no-sandbox",
        "--disable-gpu",
        "--hide-scrollbars",
        "--no-first-run",
        "--disable-background-networking",
        "--disable-component-update",
        "--disable-sync",
        "--disable-default-apps",
        "--host-resolver-rules=MAP * ~NOTFOUND",
        "--proxy-server=127.0.0.1:9",
        "--enable-logging=stderr",
        "--v=0",
        f"--user-data-dir={tmp / 'chromium-profile'}",
        f"--window-size={WINDOW[0]},{WINDOW[1]}",
        "--virtual-time-budget=10000",
        *extra,
        page.resolve().as_uri(),
    ]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=DEADLINE_S, check=False)


def _console(stderr: str) -> list[str]:
    return [line for line in stderr.splitlines() if ":CONSOLE" in line]


def check_page(page: Path, tmp: Path) -> tuple[dict[str, object], list[str], Path]:
    """(checker result, console lines, screenshot) of ``page``."""
    probe = tmp / f"{page.stem}.probe.html"
    text = page.read_text(encoding="utf-8")
    probe.write_text(re.sub(r"<head>", "<head>" + CHECKER, text, count=1), encoding="utf-8")
    r = _run(probe, tmp, "--dump-dom")
    assert r.returncode == 0, r.stderr[-2000:]
    found = re.search(r'<pre id="coop-check">(.*?)</pre>', r.stdout, re.S)
    assert found, f"the page never finished loading: {r.stdout[:500]!r}"
    result = json.loads(html.unescape(found.group(1)))
    shot = tmp / f"{page.stem}.png"
    r2 = _run(page, tmp, f"--screenshot={shot}")
    assert r2.returncode == 0, r2.stderr[-2000:]
    return result, _console(r.stderr) + _console(r2.stderr), shot


def _blank(shot: Path) -> bool:
    pixels = np.asarray(Image.open(shot).convert("L"), dtype=np.float64)
    return bool(pixels.std() < 5.0)


@pytest.fixture(scope="module")
def report(tmp_path_factory: pytest.TempPathFactory) -> Path:
    tmp = tmp_path_factory.mktemp("report")
    assert sim.main(["--duration", "1.0", "--out", str(tmp / "run"), "--no-report"]) == 0
    out = tmp / "analysis"
    assert analyze.main([str(tmp / "run" / "bag"), "--out", str(out)]) == 0
    return out / "report.html"


@pytest.mark.e2e
def test_report_renders_in_chromium(report: Path, tmp_path: Path) -> None:
    result, console, shot = check_page(report, tmp_path)
    assert not console, console
    assert result["errors"] == [], result
    assert result["broken"] == [], result
    # animation + 11 figures, all decoded by the browser
    assert result["images"] == 12, result
    assert int(str(result["text"])) > 1000 and int(str(result["height"])) > 2000, result
    assert shot.is_file() and Image.open(shot).size == WINDOW
    assert not _blank(shot)
    page = report.read_text(encoding="utf-8")
    # the first screen: run line, verdict with marks, then the animation, before the metrics
    assert page.index('class="oneline"') < page.index("<h2>Verdict</h2>")
    assert page.index("<h2>Verdict</h2>") < page.index("data:image/gif;base64,")
    assert page.index("data:image/gif;base64,") < page.index("<h2>All metrics</h2>")
    assert "\u2714 pass" in page


@pytest.mark.e2e
def test_broken_page_fails_the_checks(tmp_path: Path) -> None:
    bad = tmp_path / "bad.html"
    bad.write_text(
        "<!DOCTYPE html><html><head><title>x</title></head><body>"
        '<img src="missing.png" alt="missing"><script>console.error("boom")</script>'
        "</body></html>",
        encoding="utf-8",
    )
    result, console, shot = check_page(bad, tmp_path)
    assert result["broken"] == ["missing"], result
    errors = [str(e) for e in result["errors"]]  # type: ignore[attr-defined]
    assert any("boom" in e for e in errors) and "resource IMG failed" in errors, result
    assert console, "the console message did not reach stderr"
    empty = tmp_path / "empty.html"
    empty.write_text("<!DOCTYPE html><html><head></head><body></body></html>", encoding="utf-8")
    result, console, shot = check_page(empty, tmp_path)
    assert result["text"] == 0 and _blank(shot)
