"""report.html in a real headless Chromium: it loads without console errors, every image decodes,
and its tables hold the numbers the study computed.

Needs Debian's chromium and chromium-driver (``.ci/run`` installs them). Without them the
test is skipped, unless FLEXARM_REQUIRE_BROWSER=1 (set by ``.ci/run``), where it fails.
"""

from __future__ import annotations

import json
import os
import shutil

import pytest

from flexarm.cli import main

CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"
CHROMEDRIVER = shutil.which("chromedriver") or "/usr/bin/chromedriver"


def _driver(tmp_path):
    if not (os.path.exists(CHROMIUM) and os.path.exists(CHROMEDRIVER)):
        if os.environ.get("FLEXARM_REQUIRE_BROWSER") == "1":
            pytest.fail(f"FLEXARM_REQUIRE_BROWSER=1 but {CHROMIUM} or {CHROMEDRIVER} is missing")
        pytest.skip("Debian chromium and chromium-driver are not installed (.ci/run installs them)")
    from selenium import webdriver
    from selenium.webdriver.chrome.options import Options
    from selenium.webdriver.chrome.service import Service

    opts = Options()
    opts.binary_location = CHROMIUM
    for flag in (
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--disable-quic",
        "--no-first-run",
        "--disable-background-networking",
        "--disable-component-update",
        "--disable-sync",
        f"--user-data-dir={tmp_path / 'chromium-profile'}",
    ):
        opts.add_argument(flag)
    opts.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    return webdriver.Chrome(service=Service(CHROMEDRIVER), options=opts)


def _console(driver, *, wait: float = 1.0, until=None) -> list[dict]:
    """Browser console entries, gathered for ``wait`` s (or until ``until(entries)`` holds, at most 10 s)."""
    import time

    entries: list[dict] = []
    t0 = time.time()
    while True:
        entries += driver.get_log("browser")
        done = until(entries) if until else time.time() - t0 >= wait
        if done or time.time() - t0 > 10:
            return entries
        time.sleep(0.1)


@pytest.mark.slow
@pytest.mark.xdist_group("reproduce")  # on one worker: one session fixture, one run
def test_reproduce_report_in_headless_chromium(reproduced, tmp_path):
    out, _ = reproduced  # conftest.py: one `flexarm reproduce` for the session
    summary = json.loads((out / "summary.json").read_text())
    driver = _driver(tmp_path)
    try:
        driver.get((out / "report.html").as_uri())
        assert "paper's simulation study" in driver.title
        errors = [e for e in _console(driver) if e["level"] in ("SEVERE", "WARNING")]
        assert errors == []
        images = driver.execute_script(
            "return Array.from(document.images).map(i => [i.complete, i.naturalWidth, i.naturalHeight])"
        )
        assert len(images) == len(summary["figures"]) == 5
        assert all(ok and w > 300 and h > 200 for ok, w, h in images), images
        table = driver.execute_script(
            "const t = document.querySelector('table');"
            "const head = Array.from(t.querySelectorAll('th')).map(th => th.textContent);"
            "const rows = Array.from(t.querySelectorAll('tbody tr')).map("
            "  tr => Array.from(tr.querySelectorAll('td')).map(td => td.textContent));"
            "return [head, rows];"
        )
    finally:
        driver.quit()
    head, rows = table
    for col in ("SFC", "SFC+ESO", "SFC+SMO", "SFC+super-twisting"):
        k = head.index(col)
        shown = [float(r[k]) for r in rows if r[0].startswith("hub angle")]
        ours = summary["columns"][col]["hub_angle_rmse_deg"]
        assert shown == pytest.approx(ours, rel=5e-4)  # printed to 4 significant digits
    assert [r[head.index("paper SFC+SMO")] for r in rows][:2] == ["1.022", "1.125"]


@pytest.mark.slow
def test_the_browser_check_catches_a_console_error_and_a_broken_image(tmp_path):
    # the harness itself: a page with a script error and an undecodable image must be caught
    page = tmp_path / "bad.html"
    page.write_text(
        "<!DOCTYPE html><html><head><title>bad</title></head><body>"
        '<img src="data:image/png;base64,AAAA"><script>console.error("boom")</script></body></html>'
    )
    driver = _driver(tmp_path)
    try:
        driver.get(page.as_uri())
        entries = _console(driver, until=lambda es: any("boom" in e["message"] for e in es))
        errors = [e for e in entries if e["level"] == "SEVERE"]
        images = driver.execute_script("return Array.from(document.images).map(i => i.naturalWidth)")
    finally:
        driver.quit()
    assert any("boom" in e["message"] for e in errors)
    assert images == [0]


@pytest.mark.slow
def test_simulate_report_in_headless_chromium(tmp_path):
    assert main(["init", str(tmp_path)]) == 0
    out = tmp_path / "run"
    assert main(["simulate", str(tmp_path / "scenario.toml"), "--out", str(out), "--column", "SFC+SMO"]) == 0
    metrics = json.loads((out / "metrics.json").read_text())
    driver = _driver(tmp_path)
    try:
        driver.get((out / "report.html").as_uri())
        errors = [e for e in driver.get_log("browser") if e["level"] in ("SEVERE", "WARNING")]
        images = driver.execute_script(
            "return Array.from(document.images).map(i => i.complete && i.naturalWidth > 0)"
        )
        first = driver.execute_script(
            "const tds = document.querySelector('tbody tr').querySelectorAll('td');"
            "return Array.from(tds).map(td => td.textContent)"
        )
    finally:
        driver.quit()
    assert errors == []
    assert len(images) == 4 and all(images)
    assert first[0] == "SFC+SMO" and float(first[2]) == pytest.approx(
        metrics["columns"]["SFC+SMO"]["hub_angle_rmse_deg"][0], rel=5e-4
    )
