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
    opts.set_capability("goog:loggingPrefs", {"browser": "ALL"})  # to read CSP violations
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


def _refused(browser):
    """What the page's Content-Security-Policy refused, from the browser's console."""
    return [e["message"] for e in browser.get_log("browser") if "Content Security Policy" in e["message"]]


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
        assert _refused(browser) == []  # the policy holds for Swagger UI as it runs
        ARTIFACTS.mkdir(exist_ok=True)
        browser.save_screenshot(str(ARTIFACTS / "docs.png"))
        browser.get(srv.base + "/redoc")
        wait.until(lambda b: "/v1/tighten" in b.find_element(By.TAG_NAME, "body").text)
        assert _outside(browser, srv.base) == []
        assert _refused(browser) == []
    finally:
        srv.stop()


def test_the_map_reads_at_a_glance_live_stream_panels_errors_and_clear(browser, tmp_path):
    """Legend, scale and readout; a paper-schedule run animated live from the
    stream; the hull panel's own rows; an error outlining its feature; Clear;
    nothing fetched from outside.  Screenshots at 1400x900 and 1024x700."""
    import json
    import re

    import httpx
    from selenium.webdriver.common.action_chains import ActionChains

    data = tmp_path / "data"
    srv = start({"STON_DATA_DIR": str(data), "STON_ADMIN_TOKEN": "page"})
    try:
        examples = Path(__file__).resolve().parents[2] / "examples"
        layer = json.loads((examples / "buildings" / "obstacles.geojson").read_text())
        assert (
            httpx.put(
                srv.base + "/v1/layers/mitte", json=layer, headers={"Authorization": "Bearer page"}
            ).status_code
            == 201
        )
        browser.set_window_size(1400, 900)
        browser.get(srv.base + "/")
        wait = WebDriverWait(browser, 60)
        wait.until(EC.presence_of_element_located((By.CSS_SELECTOR, ".leaflet-container")))
        assert browser.find_element(By.CSS_SELECTOR, ".ston-legend").text.startswith("route as sent")
        assert browser.find_element(By.CSS_SELECTOR, ".leaflet-control-scale-line").text.endswith("m")
        assert browser.find_elements(By.CSS_SELECTOR, ".ston-grid-label")
        ActionChains(browser).move_to_element_with_offset(
            browser.find_element(By.ID, "map"), 40, 40
        ).perform()
        assert "EPSG:4326" in browser.find_element(By.ID, "readout").text
        # The server's layers are offered as obstacles, and drawn in view.
        wait.until(lambda b: len(b.find_elements(By.CSS_SELECTOR, "#layer option")) == 2)
        Select(browser.find_element(By.ID, "layer")).select_by_value("mitte")
        wait.until(EC.presence_of_element_located((By.CSS_SELECTOR, "path.ston-server-feature")))
        browser.find_element(By.ID, "clear").click()
        assert not browser.find_elements(By.CSS_SELECTOR, "path.ston-server-feature")

        # The real example carries its data's attribution while it is shown.
        Select(browser.find_element(By.ID, "example")).select_by_value("osm-finland")
        wait.until(EC.presence_of_element_located((By.CSS_SELECTOR, "path.ston-input-route")))
        attribution = browser.find_element(By.CSS_SELECTOR, ".leaflet-control-attribution")
        assert "OpenStreetMap" in attribution.text and "ODbL" in attribution.text
        browser.find_element(By.ID, "clear").click()
        assert (
            "OpenStreetMap" not in browser.find_element(By.CSS_SELECTOR, ".leaflet-control-attribution").text
        )

        # Live: the winding example on the paper's schedule, frame by frame.
        Select(browser.find_element(By.ID, "example")).select_by_value("winding")
        wait.until(EC.presence_of_element_located((By.CSS_SELECTOR, "path.ston-input-route")))
        assert not browser.find_element(By.ID, "opt-clearance_m").is_displayed()  # tighten has none
        Select(browser.find_element(By.ID, "opt-schedule")).select_by_value("paper")
        browser.find_element(By.ID, "opt-deadline_ms").send_keys("20000")
        speed = browser.find_element(By.ID, "speed")  # the fastest, to keep the test short
        browser.execute_script(
            "arguments[0].value = arguments[0].max; arguments[0].dispatchEvent(new Event('input'))", speed
        )
        browser.find_element(By.ID, "run").click()
        wait.until(lambda b: "(live)" in b.find_element(By.ID, "sweep-label").text)  # paced: seen as it plays
        wait.until(EC.presence_of_element_located((By.CSS_SELECTOR, "path.ston-result")))
        label = browser.find_element(By.ID, "sweep-label")
        frames = int(label.get_attribute("data-frames"))
        # Each frame was drawn as it came, before the answer.
        assert frames >= 10 and int(label.get_attribute("data-live")) == frames, frames
        sweeps = int(browser.find_element(By.ID, "d-sweeps").text.split()[0])
        assert int(browser.find_element(By.ID, "sweep").get_attribute("max")) == frames and sweeps >= frames
        # Past 200 sweeps the stream is thinned, not cut off: fewer frames than sweeps, the last near the end.
        shown = browser.find_element(By.ID, "d-sweeps").text
        assert (
            sweeps > 200 and frames < sweeps and re.search(r"shown: every \d+(st|nd|rd|th) at the end", shown)
        )
        assert not re.search(r"\b(\d*[02-9])?(1th|2th|3th)\b", shown), shown
        # The result is drawn over the string at a sweep, whatever came last.
        z = browser.execute_script(
            "const z = (s) => Number(getComputedStyle(document.querySelector(s).closest('.leaflet-pane')).zIndex);"
            "return [z('path.ston-snapshot'), z('path.ston-result')]"
        )
        assert z[1] > z[0], z
        side = browser.find_element(By.ID, "side")
        assert browser.execute_script("return arguments[0].scrollHeight <= arguments[0].clientHeight", side)
        ARTIFACTS.mkdir(exist_ok=True)
        assert browser.save_screenshot(str(ARTIFACTS / "map-live-1400x900.png"))

        # Smooth's panel: lengths with units, processor counts that add up, its clearance field.
        browser.find_element(By.CSS_SELECTOR, 'input[value="smooth"]').click()
        assert browser.find_element(By.ID, "opt-clearance_m").is_displayed()
        assert not browser.find_element(By.ID, "opt-schedule").is_displayed()
        browser.find_element(By.ID, "run").click()
        wait.until(
            lambda b: (
                b.find_element(By.ID, "d-stop").text
                and "(live)" not in b.find_element(By.ID, "sweep-label").text
            )
        )
        assert browser.find_element(By.ID, "d-after").text.endswith(" m")
        browser.find_element(By.CSS_SELECTOR, "#details summary").click()  # behind a toggle
        got = re.fullmatch(
            r"(\d+) points at the start, (\d+) at the end \((\d+) added, (\d+) removed\)",
            browser.find_element(By.ID, "d-processors").text,
        )
        assert got, browser.find_element(By.ID, "d-processors").text
        a, b, ins, ret = map(int, got.groups())
        assert b == a + ins - ret

        # The hull's panel: points in, vertices out, area, perimeter.
        Select(browser.find_element(By.ID, "example")).select_by_value("hull")
        wait.until(lambda b: b.find_element(By.CSS_SELECTOR, 'input[value="hull"]').is_selected())
        browser.find_element(By.ID, "run").click()
        wait.until(lambda b: b.find_element(By.ID, "d-area").text)
        assert browser.find_element(By.ID, "d-points").text.endswith(" points")
        assert browser.find_element(By.ID, "d-vertices").text.endswith(" vertices")
        assert browser.find_element(By.ID, "d-area").text.endswith("m²")
        assert browser.find_element(By.ID, "d-perimeter").text.endswith("m")
        assert not browser.find_element(By.ID, "d-before").is_displayed()

        # An error names a feature, and the map outlines it.
        bad = {"type": "FeatureCollection", "features": [*layer["features"]]}
        ring = layer["features"][0]["geometry"]["coordinates"][0]
        cx = sum(p[0] for p in ring[:-1]) / (len(ring) - 1)
        cy = sum(p[1] for p in ring[:-1]) / (len(ring) - 1)
        bad["features"].append(
            {
                "type": "Feature",
                "properties": {},
                "geometry": {"type": "LineString", "coordinates": [[cx, cy], [cx + 0.002, cy + 0.002]]},
            }
        )
        f = tmp_path / "through.geojson"
        f.write_text(json.dumps(bad))
        browser.find_element(By.ID, "file").send_keys(str(f))
        wait.until(EC.presence_of_element_located((By.CSS_SELECTOR, "path.ston-input-route")))
        browser.find_element(By.CSS_SELECTOR, 'input[value="tighten"]').click()
        browser.find_element(By.ID, "run").click()
        wait.until(
            lambda b: b.find_element(By.ID, "err-obstacles").text or b.find_element(By.ID, "err-general").text
        )
        wait.until(EC.presence_of_element_located((By.CSS_SELECTOR, "path.ston-error-feature")))
        browser.set_window_size(1024, 700)
        time.sleep(0.3)
        assert browser.save_screenshot(str(ARTIFACTS / "map-error-1024x700.png"))

        # Clear resets everything.
        browser.find_element(By.ID, "clear").click()
        assert (
            Select(browser.find_element(By.ID, "example")).first_selected_option.get_attribute("value") == ""
        )
        assert not browser.find_elements(
            By.CSS_SELECTOR, "path.ston-error-feature, path.ston-result, path.ston-input-route"
        )
        assert all(not e.text for e in browser.find_elements(By.CSS_SELECTOR, ".error"))
        assert _outside(browser, srv.base) == []
        assert _refused(browser) == []  # the page runs under its policy: Leaflet, tiles, streams
    finally:
        srv.stop()


def _rect(browser, el):
    return browser.execute_script(
        "const r = arguments[0].getBoundingClientRect(); return [r.left, r.top, r.right, r.bottom]", el
    )


def _meet(a, b) -> bool:
    return a[0] < b[2] and b[0] < a[2] and a[1] < b[3] and b[1] < a[3]


def _union(rects):
    return [
        min(r[0] for r in rects),
        min(r[1] for r in rects),
        max(r[2] for r in rects),
        max(r[3] for r in rects),
    ]


def test_a_map_users_day(browser, tmp_path):
    """The page as a map user meets it: a run fits the route, not 276 buildings, with a button for
    all of them; no control, label or legend over the data; a file or Clear starts afresh; words
    for a map user, with the solver's counts behind a toggle; an OpenStreetMap layer imported with
    `ston layer import` shows its attribution; icons drawn, not taken from a font.  Screenshots in
    tests/artifacts/day-*.png."""
    import json

    from service.cli import main

    data = tmp_path / "data"
    pbf = Path(__file__).resolve().parents[2] / "examples" / "osm-finland" / "town.osm.pbf"
    args = ["layer", "import", "town", str(pbf), "--source-layer", "multipolygons"]
    assert main([*args, "--where", "building IS NOT NULL", "--data-dir", str(data), "-q"]) == 0
    srv = start({"STON_DATA_DIR": str(data)})
    ARTIFACTS.mkdir(exist_ok=True)
    try:
        browser.set_window_size(1400, 900)
        browser.get(srv.base + "/")
        wait = WebDriverWait(browser, 60)
        wait.until(EC.presence_of_element_located((By.CSS_SELECTOR, ".leaflet-container")))
        # The legend is in the side panel, not on the map.
        legend = browser.find_element(By.CSS_SELECTOR, ".ston-legend")
        assert legend.find_element(By.XPATH, "ancestor::aside") and "route as sent" in legend.text
        Select(browser.find_element(By.ID, "example")).select_by_value("osm-finland")
        wait.until(EC.presence_of_element_located((By.CSS_SELECTOR, "path.ston-input-route")))
        # The schedule's words fit their box.
        clipped = browser.execute_script(
            "const s = document.getElementById('opt-schedule'), g = document.createElement('canvas').getContext('2d');"
            "g.font = getComputedStyle(s).font;"
            "return [...s.options].filter(o => g.measureText(o.text).width > s.clientWidth - 24).map(o => o.text)"
        )
        assert clipped == []
        browser.find_element(By.ID, "run").click()
        wait.until(lambda b: b.find_element(By.ID, "d-stop").text)
        time.sleep(0.4)  # the fit's animation
        box = _rect(browser, browser.find_element(By.ID, "map"))
        data_rect = _union(
            [
                _rect(browser, e)
                for e in browser.find_elements(By.CSS_SELECTOR, "path.ston-result, path.ston-input-route")
            ]
        )
        # The route and its result fill the map, inside it ...
        assert (
            box[0] <= data_rect[0]
            and data_rect[2] <= box[2]
            and box[1] <= data_rect[1]
            and data_rect[3] <= box[3]
        )
        assert (
            max(
                (data_rect[2] - data_rect[0]) / (box[2] - box[0]),
                (data_rect[3] - data_rect[1]) / (box[3] - box[1]),
            )
            > 0.6
        )
        # ... and nothing on the map sits over them: controls, readout, scale, attribution, labels.
        overlays = browser.find_elements(By.CSS_SELECTOR, ".leaflet-control, .ston-grid-label")
        assert overlays and not [
            o.get_attribute("class") for o in overlays if _meet(_rect(browser, o), data_rect)
        ]
        # The graticule's labels keep off the scale bar and the readout.
        fixed = [
            _rect(browser, e)
            for e in browser.find_elements(By.CSS_SELECTOR, ".leaflet-control-scale, #readout")
        ]
        labels = [_rect(browser, e) for e in browser.find_elements(By.CSS_SELECTOR, ".ston-grid-label")]
        assert labels and not any(_meet(a, b) for a in labels for b in fixed)
        buildings = browser.find_elements(
            By.CSS_SELECTOR, ".leaflet-overlay-pane path:not(.ston-input-route)"
        )
        inside = lambda: sum(_meet(_rect(browser, e), box) for e in buildings)  # noqa: E731
        assert inside() < len(buildings)  # some of the 276 are off the map
        # Words for a map user; the solver's counts behind a toggle.
        assert int(browser.find_element(By.ID, "d-bends").text) >= 1
        assert not browser.find_element(By.ID, "d-processors").is_displayed()
        assert "processors" not in browser.find_element(By.ID, "result").text
        assert browser.save_screenshot(str(ARTIFACTS / "day-run-fits-the-route.png"))
        browser.find_element(By.ID, "fit-all").click()
        time.sleep(0.4)
        assert inside() == len(buildings)
        assert browser.save_screenshot(str(ARTIFACTS / "day-all-obstacles.png"))

        # A file starts afresh: mode and schedule back to their defaults.
        browser.find_element(By.CSS_SELECTOR, 'input[value="smooth"]').click()
        browser.find_element(By.ID, "opt-clearance_m").send_keys("2")
        route = json.loads(
            (Path(__file__).resolve().parents[2] / "examples" / "buildings" / "route.geojson").read_text()
        )
        f = tmp_path / "route.geojson"
        f.write_text(json.dumps(route))
        browser.find_element(By.ID, "file").send_keys(str(f))
        wait.until(lambda b: b.find_element(By.CSS_SELECTOR, 'input[value="tighten"]').is_selected())
        assert browser.find_element(By.ID, "opt-schedule").get_attribute("value") == "fast"
        assert browser.find_element(By.ID, "opt-clearance_m").get_attribute("value") == ""
        assert browser.find_element(By.ID, "result").is_displayed() is False
        # Hull with a route on the map says it leaves the route out.
        assert not browser.find_element(By.ID, "mode-note").is_displayed()
        browser.find_element(By.CSS_SELECTOR, 'input[value="hull"]').click()
        assert "route is not sent" in browser.find_element(By.ID, "mode-note").text
        browser.find_element(By.ID, "clear").click()
        assert browser.find_element(By.CSS_SELECTOR, 'input[value="tighten"]').is_selected()
        assert not browser.find_element(By.ID, "mode-note").is_displayed()

        # A layer imported from OpenStreetMap carries its attribution onto the map, and off it.
        Select(browser.find_element(By.ID, "layer")).select_by_value("town")
        wait.until(EC.presence_of_element_located((By.CSS_SELECTOR, "path.ston-server-feature")))
        credit = lambda: browser.find_element(By.CSS_SELECTOR, ".leaflet-control-attribution").text  # noqa: E731
        wait.until(lambda b: "© OpenStreetMap contributors, ODbL 1.0" in credit())
        assert browser.save_screenshot(str(ARTIFACTS / "day-osm-layer-attribution.png"))
        browser.find_element(By.ID, "clear").click()
        assert "OpenStreetMap" not in credit()

        # Play and pause are drawn (SVG), so they show with any font.
        Select(browser.find_element(By.ID, "example")).select_by_value("winding")
        wait.until(EC.presence_of_element_located((By.CSS_SELECTOR, "path.ston-input-route")))
        Select(browser.find_element(By.ID, "opt-schedule")).select_by_value("paper")
        browser.find_element(By.ID, "run").click()
        wait.until(lambda b: b.find_element(By.ID, "d-stop").text)
        play = browser.find_element(By.ID, "play")
        shapes = lambda: [  # noqa: E731
            p.get_attribute("class")
            for p in play.find_elements(By.CSS_SELECTOR, "svg path")
            if p.is_displayed()
        ]
        assert shapes() == ["play"]
        browser.execute_script("document.getElementById('speed').value = 1")
        play.click()
        assert shapes() == ["pause"] and play.get_attribute("aria-label") == "pause"
        glyph = play.find_element(By.CSS_SELECTOR, "svg path.pause").rect
        assert glyph["width"] >= 5 and glyph["height"] >= 5
        assert play.screenshot(str(ARTIFACTS / "day-pause-button.png"))
        play.click()
        assert shapes() == ["play"]
        assert _refused(browser) == [] and _outside(browser, srv.base) == []
    finally:
        srv.stop()


def test_plan_from_two_clicks_and_pick_an_alternative(browser):
    """Plan mode: two clicks on the map, Run, the paths in their own colours with their lengths,
    shortest first; picking one draws it over the others.  Screenshot tests/artifacts/day-plan.png."""
    from selenium.webdriver.common.action_chains import ActionChains

    srv = start()
    try:
        browser.set_window_size(1400, 900)
        browser.get(srv.base + "/")
        wait = WebDriverWait(browser, 60)
        wait.until(EC.presence_of_element_located((By.CSS_SELECTOR, ".leaflet-container")))
        Select(browser.find_element(By.ID, "example")).select_by_value("buildings")
        wait.until(EC.presence_of_element_located((By.CSS_SELECTOR, "path.ston-input-route")))
        browser.find_element(By.CSS_SELECTOR, 'input[value="plan"]').click()
        assert browser.find_element(By.ID, "opt-alternatives").is_displayed()
        assert not browser.find_element(By.ID, "speed").is_displayed()

        # Two clicks with Draw route, on the example route's two ends (open ground), in its place.
        # The example's route runs west to east in a straight line: its box's two ends are its own.
        def route_box() -> list[float]:
            return browser.execute_script(
                "const r = document.querySelector('path.ston-input-route').getBoundingClientRect();"
                "return [r.left, r.top, r.right, r.bottom]"
            )

        mr0 = browser.find_element(By.ID, "map").rect

        def settled(_b) -> list[float] | bool:
            # Once the fit's animation is over: the box holds still, inside the map.
            a = route_box()
            time.sleep(0.2)
            b = route_box()
            inside = (
                mr0["x"] < b[0]
                and b[2] < mr0["x"] + mr0["width"]
                and mr0["y"] < b[1]
                and b[3] < mr0["y"] + mr0["height"]
            )
            return b if a == b and inside else False

        box = wait.until(settled)
        mid = (box[1] + box[3]) / 2
        ends = [(box[0] + 3, mid), (box[2] - 3, mid)]
        m = browser.find_element(By.ID, "map")
        mr = m.rect
        browser.find_element(By.ID, "tool-route").click()
        for x, y in ends:
            ActionChains(browser).move_to_element_with_offset(
                m, x - mr["x"] - mr["width"] / 2, y - mr["y"] - mr["height"] / 2
            ).click().perform()
            time.sleep(0.6)  # apart: two clicks at once are a double click, which zooms
        d = browser.find_element(By.CSS_SELECTOR, "path.ston-input-route").get_attribute("d")
        assert d.count("L") == 1, d  # two points: from and to
        browser.find_element(By.ID, "run").click()
        wait.until(lambda b: len(b.find_elements(By.CSS_SELECTOR, "#plan-list li")) >= 2)
        items = browser.find_elements(By.CSS_SELECTOR, "#plan-list li")
        paths = browser.find_elements(By.CSS_SELECTOR, "path.ston-plan-path")
        assert len(paths) == len(items)
        assert "(shortest)" in items[0].text and "(+" in items[1].text
        colours = {p.get_attribute("stroke") for p in paths}
        assert len(colours) == len(paths)  # each its own colour

        def widths() -> list[float]:  # by rank: picking one brings its path to the front of the DOM
            return [
                float(
                    browser.find_element(By.CSS_SELECTOR, f"path.ston-plan-{k}").get_attribute("stroke-width")
                )
                for k in range(1, len(items) + 1)
            ]

        assert widths()[0] > widths()[1]
        items[1].find_element(By.TAG_NAME, "input").click()
        assert widths()[1] > widths()[0] and "picked" in items[1].get_attribute("class")
        ARTIFACTS.mkdir(exist_ok=True)
        time.sleep(0.3)
        assert browser.save_screenshot(str(ARTIFACTS / "day-plan.png"))
        assert _refused(browser) == []
    finally:
        srv.stop()


def test_a_dropped_file_in_web_mercator_is_drawn_where_it_lies_and_another_crs_is_named(browser, tmp_path):
    """A GeoJSON in EPSG:3857 with the 2008 crs member (as GDAL and QGIS write it) is taken to
    lon/lat and answered as the same file in lon/lat is; a file in another CRS, or in metres with
    no crs member, is refused by name before anything is drawn."""
    import json

    from pyproj import Transformer

    ex = Path(__file__).resolve().parents[2] / "examples" / "buildings"
    route = json.loads((ex / "route.geojson").read_text())
    obstacles = json.loads((ex / "obstacles.geojson").read_text())
    both = {"type": "FeatureCollection", "features": [route, *obstacles["features"]]}
    to = Transformer.from_crs(4326, 3857, always_xy=True).transform

    def moved(c):
        return list(to(*c[:2])) if isinstance(c[0], (int, float)) else [moved(x) for x in c]

    merc = json.loads(json.dumps(both))
    for f in merc["features"]:
        f["geometry"]["coordinates"] = moved(f["geometry"]["coordinates"])
    merc["crs"] = {"type": "name", "properties": {"name": "urn:ogc:def:crs:EPSG::3857"}}
    files = {"lonlat": both, "merc": merc}
    for name, doc in files.items():
        (tmp_path / f"{name}.geojson").write_text(json.dumps(doc))
    utm = {
        **json.loads(json.dumps(merc)),
        "crs": {"type": "name", "properties": {"name": "urn:ogc:def:crs:EPSG::32633"}},
    }
    (tmp_path / "utm.geojson").write_text(json.dumps(utm))
    bare = {k: v for k, v in merc.items() if k != "crs"}
    (tmp_path / "bare.geojson").write_text(json.dumps(bare))
    srv = start()
    try:
        browser.get(srv.base + "/")
        wait = WebDriverWait(browser, 60)
        wait.until(EC.presence_of_element_located((By.CSS_SELECTOR, ".leaflet-container")))
        lengths = {}
        for name in files:
            browser.find_element(By.ID, "clear").click()
            browser.find_element(By.ID, "file").send_keys(str(tmp_path / f"{name}.geojson"))
            wait.until(EC.presence_of_element_located((By.CSS_SELECTOR, "path.ston-input-route")))
            browser.find_element(By.ID, "run").click()
            wait.until(EC.presence_of_element_located((By.CSS_SELECTOR, "path.ston-result")))
            lengths[name] = browser.find_element(By.ID, "d-after").text
        assert lengths["merc"] == lengths["lonlat"] and lengths["merc"].endswith(" m")
        for name, says in (
            ("utm", "its crs is urn:ogc:def:crs:EPSG::32633"),
            ("bare", "is not longitude and latitude"),
        ):
            browser.find_element(By.ID, "clear").click()
            browser.find_element(By.ID, "file").send_keys(str(tmp_path / f"{name}.geojson"))
            wait.until(lambda b: b.find_element(By.ID, "err-general").text)
            text = browser.find_element(By.ID, "err-general").text
            assert text.startswith(f"{name}.geojson: ") and says in text, text
            assert not browser.find_elements(By.CSS_SELECTOR, "path.ston-input-route")
    finally:
        srv.stop()
