"""The leaderboard page in a real browser: Debian's headless Chromium driven by Selenium.

The page is opened from ``file://`` (no server, and the browser is started with its network
features off), a column is sorted by clicking its header twice, the order of the rows is checked
against the numbers of ``leaderboard.json``, and every figure is checked to have loaded. CI
installs ``chromium`` and ``chromium-driver`` (``.ci/run``), so the test must not skip there.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path

import pytest
from selenium import webdriver
from selenium.webdriver.chrome.service import Service
from selenium.webdriver.common.by import By

from evoplan_gym.eval.leaderboard import build_leaderboard

ROOT = Path(__file__).parents[2]
RUNS = ROOT / "results" / "runs"
PICKED = [
    "crowdnav_ppo_off",
    "crowdnav_ppo_pedestrian_stop",
    "crowdnav_ppo_pedestrian_mpc",
    "crowdnav_bc_off",
    "crowdnav_bc_pedestrian_mpc",
]


def _browser_paths() -> tuple[str, str]:
    chromium = shutil.which("chromium") or shutil.which("chromium-browser")
    driver = shutil.which("chromedriver")
    if chromium is None or driver is None:
        if os.environ.get("CI"):
            pytest.fail("CI must have chromium and chromium-driver (.ci/run installs them)")
        pytest.skip("apt-get install chromium chromium-driver to run the browser test")
    return chromium, driver


@pytest.fixture(scope="module")
def browser() -> Iterator[webdriver.Chrome]:
    chromium, driver = _browser_paths()
    options = webdriver.ChromeOptions()
    options.binary_location = chromium
    with tempfile.TemporaryDirectory(prefix="evoplan-chromium-") as profile:
        for flag in (
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
            "--no-first-run",
            f"--user-data-dir={profile}",
        ):
            options.add_argument(flag)
        chrome = webdriver.Chrome(options=options, service=Service(driver))
        try:
            yield chrome
        finally:
            chrome.quit()


def test_sorting_by_clicking_and_every_figure_loads(
    browser: webdriver.Chrome, tmp_path: Path
) -> None:
    result = build_leaderboard([RUNS / f"{name}.jsonl" for name in PICKED], tmp_path)
    success = {row["label"]: row["summary"]["SR_pct"] for row in result["boards"][0]["rows"]}
    browser.get((tmp_path / "index.html").as_uri())
    table = browser.find_element(By.ID, "board-crowdnav")
    headers = [th.text for th in table.find_elements(By.CSS_SELECTOR, "thead th")]
    column = headers.index("SR%")

    def shown() -> tuple[list[str], list[float]]:
        rows = table.find_elements(By.CSS_SELECTOR, "tbody tr")
        cells = [row.find_elements(By.TAG_NAME, "td") for row in rows]
        return [c[0].text for c in cells], [float(c[column].text) for c in cells]

    assert shown()[0] == PICKED  # the files' order before any click
    sr = table.find_elements(By.CSS_SELECTOR, "thead th")[column]
    sr.click()
    labels, values = shown()
    assert sr.get_attribute("aria-sort") == "ascending"
    assert values == sorted(values) and sorted(labels) == sorted(PICKED)
    assert [success[label] for label in labels] == sorted(success.values())
    sr.click()
    labels, values = shown()
    assert sr.get_attribute("aria-sort") == "descending"
    assert [success[label] for label in labels] == sorted(success.values(), reverse=True)
    assert labels[0] == "crowdnav_bc_pedestrian_mpc"  # 87.5%, the best of these

    run = table.find_elements(By.CSS_SELECTOR, "thead th")[0]
    run.click()  # a text column sorts by its text
    assert shown()[0] == sorted(PICKED)

    # self-contained: no network fetch (a CDN script would be listed; file:// ones are not),
    # no external script or stylesheet, every figure embedded
    fetched = browser.execute_script(
        "return performance.getEntriesByType('resource').map((entry) => entry.name)"
    )
    assert fetched == []
    assert browser.find_elements(By.CSS_SELECTOR, "script[src], link[rel=stylesheet]") == []
    images = browser.find_elements(By.TAG_NAME, "img")
    assert images
    for image in images:
        assert image.get_attribute("src").startswith("data:image/png;base64,")
        assert browser.execute_script(
            "return arguments[0].complete && arguments[0].naturalWidth > 0", image
        ), image.get_attribute("alt")
