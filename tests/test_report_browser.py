"""The reproduction's HTML report in a real browser: headless Chromium from the OS packages
(`make test-browser` installs them). Every image must load, every Meshcat recording must open
without a console error, and screenshots are saved beside the report for a person to look at.

The report is $FORCEALIGN_REPORT, else out/demo/report.html (`make demo`), else a micro
reproduction built here first.
"""

from __future__ import annotations

import os
import shutil
import time
from pathlib import Path

import pytest

pytestmark = [pytest.mark.browser, pytest.mark.slow]

DEMO_REPORT = Path(__file__).parents[1] / "out" / "demo" / "report.html"


@pytest.fixture(scope="module")
def report(tmp_path_factory) -> Path:
    given = os.environ.get("FORCEALIGN_REPORT")
    if given:
        path = Path(given)
        assert path.is_file(), f"FORCEALIGN_REPORT={given}: no such file"
        return path
    if DEMO_REPORT.is_file():
        return DEMO_REPORT
    from forcealign.pipeline.reproduce import run
    from forcealign.reports.reproduction_report import write_report
    from test_reproduce import MICRO

    out = tmp_path_factory.mktemp("report")
    _, page = write_report(run(scale=MICRO, out=out, workers=2, progress=False, log=None))
    return page


@pytest.fixture(scope="module")
def browser():
    webdriver = pytest.importorskip("selenium.webdriver")
    from selenium.webdriver.chrome.service import Service

    chromium, driver = shutil.which("chromium") or shutil.which("chromium-browser"), shutil.which("chromedriver")
    if chromium is None or driver is None:
        pytest.fail("headless Chromium is not installed: run `make browser` (apt-get install chromium chromium-driver)")
    options = webdriver.ChromeOptions()
    options.binary_location = chromium
    for flag in ("--headless=new", "--no-sandbox", "--disable-dev-shm-usage", "--window-size=1280,1600",
                 "--enable-unsafe-swiftshader", "--use-angle=swiftshader", "--no-first-run", "--disable-background-networking"):
        options.add_argument(flag)
    options.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    # Service(path): selenium then needs no download of its own driver.
    session = webdriver.Chrome(service=Service(driver), options=options)
    try:
        yield session
    finally:
        session.quit()


def _errors(session) -> list[str]:
    return [entry["message"] for entry in session.get_log("browser") if entry["level"] == "SEVERE"]


def test_every_image_loads_and_the_page_is_screenshotted(report, browser):
    browser.get(report.resolve().as_uri())
    images = browser.execute_script(
        "return Array.from(document.images).map(i => [i.alt, i.complete, i.naturalWidth, i.naturalHeight]);"
    )
    expected = (report.parent / "report.md").read_text().count("![")
    assert len(images) == expected > 0
    broken = [alt for alt, complete, width, height in images if not (complete and width > 100 and height > 100)]
    assert not broken, f"images that did not load: {broken}"
    assert not _errors(browser)
    shots = report.parent / "screenshots"
    shots.mkdir(exist_ok=True)
    height = browser.execute_script("return document.body.scrollHeight")
    browser.set_window_size(1280, min(int(height), 16000))
    assert browser.save_screenshot(str(shots / "report.png"))
    print(f"screenshot: {shots / 'report.png'}")


def test_each_meshcat_recording_opens_without_a_console_error(report, browser):
    browser.get(report.resolve().as_uri())
    links = browser.execute_script(
        "return Array.from(document.querySelectorAll('a')).map(a => a.getAttribute('href')).filter(h => h.endsWith('.html'));"
    )
    assert links, "the report links no recording"
    browser.set_window_size(1280, 900)
    shots = report.parent / "screenshots"
    shots.mkdir(exist_ok=True)
    for link in links:
        page = (report.parent / link).resolve()
        assert page.is_file(), link
        browser.get(page.as_uri())
        deadline = time.monotonic() + 30.0
        while time.monotonic() < deadline and not browser.execute_script("return document.querySelector('canvas') !== null;"):
            time.sleep(0.5)
        assert browser.execute_script("return document.querySelector('canvas') !== null;"), f"{link}: no Meshcat canvas"
        time.sleep(2.0)  # let the scene and its animation load
        assert not _errors(browser), f"{link}: console errors"
        if Path(link).stem.startswith("fastening_"):
            assert_framed_on_the_head(browser, link)
        assert browser.save_screenshot(str(shots / f"{Path(link).stem}.png"))


def assert_framed_on_the_head(browser, link: str) -> None:
    """The recording opens looking at the head from about 10 cm, not at the whole cell from
    metres away. Distances do not depend on the viewer's y-up frame: the camera within
    0.2 m of its target, the target as far from the arm's base as a screw stands (0.3-1 m)."""
    camera, target = browser.execute_script(
        "const c = viewer.camera.getWorldPosition(new MeshCat.THREE.Vector3());"
        "return [c.toArray(), viewer.controls.target.toArray()];"
    )
    distance = sum((a - b) ** 2 for a, b in zip(camera, target)) ** 0.5
    reach = sum(v**2 for v in target) ** 0.5
    assert distance < 0.2 and 0.3 < reach < 1.0, f"{link}: camera at {camera}, looking at {target}"
