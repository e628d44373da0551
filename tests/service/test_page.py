"""The map page in a real headless Chromium (Debian's chromium and chromium-driver) against a real server.

A missing browser fails this test: `make test` installs it (`make browser`).
"""

import shutil
import time
from pathlib import Path

import pytest
from selenium import webdriver
from selenium.webdriver.chrome.service import Service
from selenium.webdriver.common.by import By
from selenium.webdriver.support import expected_conditions as EC
from selenium.webdriver.support.ui import Select, WebDriverWait

from ._server import start

ARTIFACTS = Path(__file__).resolve().parents[1] / "artifacts"
FLAGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
    "--disable-quic",
    "--window-size=1200,800",
    # No host but this machine resolves: anything fetched from outside fails.
    "--host-resolver-rules=MAP * ~NOTFOUND, EXCLUDE 127.0.0.1",
]


def test_page_is_served_with_its_libraries(client):
    r = client.get("/")
    assert r.status_code == 200 and "text/html" in r.headers["content-type"]
    assert "/static/vendor/leaflet/leaflet.js" in r.text and "cdn" not in r.text.lower()
    assert client.get("/static/vendor/leaflet/leaflet.js").status_code == 200
    assert client.get("/static/app.js").status_code == 200
    ex = client.get("/examples/buildings/route.geojson")
    assert ex.status_code == 200 and ex.json()["geometry"]["type"] == "LineString"


@pytest.fixture(scope="module")
def browser(tmp_path_factory):
    chromium, driver = shutil.which("chromium"), shutil.which("chromedriver")
    assert chromium and driver, (
        "headless Chromium is required: run `make browser` (Debian chromium, chromium-driver)"
    )
    opts = webdriver.ChromeOptions()
    opts.binary_location = chromium
    for f in FLAGS:
        opts.add_argument(f)
    opts.add_argument(f"--user-data-dir={tmp_path_factory.mktemp('chromium')}")
    b = webdriver.Chrome(options=opts, service=Service(executable_path=driver))
    yield b
    b.quit()


def test_load_an_example_tighten_and_play_the_sweeps(browser):
    srv = start()
    try:
        browser.get(srv.base + "/")
        wait = WebDriverWait(browser, 30)
        wait.until(EC.presence_of_element_located((By.CSS_SELECTOR, ".leaflet-container")))
        Select(browser.find_element(By.ID, "example")).select_by_value("buildings")
        wait.until(EC.presence_of_element_located((By.CSS_SELECTOR, "path.ston-input-route")))
        browser.find_element(By.ID, "opt-deadline_ms").send_keys("5000")
        assert not browser.find_elements(By.CSS_SELECTOR, "path.ston-result")
        browser.find_element(By.ID, "run").click()
        wait.until(EC.presence_of_element_located((By.CSS_SELECTOR, "path.ston-result")))
        # The diagnostics panel shows the numbers of this run.
        assert browser.find_element(By.ID, "result").is_displayed()
        before = browser.find_element(By.ID, "d-before").text
        after = browser.find_element(By.ID, "d-after").text
        assert before.endswith(" m") and after.endswith(" m") and before != after
        assert int(browser.find_element(By.ID, "d-sweeps").text) >= 1
        # The sweep slider moves the snapshot layer.
        slider = browser.find_element(By.ID, "sweep")
        assert int(slider.get_attribute("max")) >= 1
        snap = lambda: browser.find_element(By.CSS_SELECTOR, "path.ston-snapshot").get_attribute("d")  # noqa: E731
        last = snap()
        browser.execute_script(
            "const s = arguments[0]; s.value = 0; s.dispatchEvent(new Event('input'));", slider
        )
        assert browser.find_element(By.ID, "sweep-label").text == "sweep 0"
        assert snap() != last
        # Play steps through the sweeps by itself.
        browser.find_element(By.ID, "play").click()
        wait.until(lambda b: b.find_element(By.ID, "sweep-label").text != "sweep 0")
        # A bad option comes back as a readable message next to its input.
        browser.find_element(By.ID, "opt-epsilon").send_keys("5")
        browser.find_element(By.ID, "run").click()
        wait.until(lambda b: b.find_element(By.ID, "err-epsilon").text)
        assert "/options/epsilon" in browser.find_element(By.ID, "err-epsilon").text
        ARTIFACTS.mkdir(exist_ok=True)
        browser.find_element(By.ID, "opt-epsilon").clear()
        browser.find_element(By.ID, "run").click()
        wait.until(EC.presence_of_element_located((By.CSS_SELECTOR, "path.ston-result")))
        time.sleep(0.3)
        shot = ARTIFACTS / "map-page.png"
        assert browser.save_screenshot(str(shot)) and shot.stat().st_size > 10_000
    finally:
        srv.stop()


def _outside(browser, base):
    """Every resource the page fetched that did not come from the service."""
    names = browser.execute_script("return performance.getEntriesByType('resource').map(e => e.name)")
    return [n for n in names if not n.startswith(base)]


def test_docs_and_redoc_render_offline(browser):
    srv = start()
    try:
        browser.get(srv.base + "/docs")
        wait = WebDriverWait(browser, 30)
        wait.until(lambda b: len(b.find_elements(By.CSS_SELECTOR, ".opblock")) >= 3)
        paths = {e.text for e in browser.find_elements(By.CSS_SELECTOR, ".opblock-summary-path")}
        assert {"/v1/tighten", "/v1/smooth", "/v1/hull"} <= paths
        assert _outside(browser, srv.base) == []
        ARTIFACTS.mkdir(exist_ok=True)
        browser.save_screenshot(str(ARTIFACTS / "docs.png"))
        browser.get(srv.base + "/redoc")
        wait.until(lambda b: "/v1/tighten" in b.find_element(By.TAG_NAME, "body").text)
        assert _outside(browser, srv.base) == []
    finally:
        srv.stop()
