/* The STON map page: draw or load a route and obstacles, run the service, play the sweeps. */
(function () {
  "use strict";
  const $ = (id) => document.getElementById(id);
  const map = L.map("map", { zoomSnap: 0.25 }).setView([52.5167, 13.39], 17);
  const tileUrl = document.body.dataset.tileUrl;
  const tiles = tileUrl && tileUrl.indexOf("{{") < 0;
  if (tiles) {
    const attribution = document.body.dataset.tileAttribution;
    L.tileLayer(tileUrl, { maxZoom: 22, attribution: attribution && attribution.indexOf("{{") < 0 ? attribution : "" }).addTo(map);
  }
  L.control.scale({ metric: true, imperial: false, maxWidth: 160 }).addTo(map);

  // A labelled graticule, in a pane under the tiles when there are tiles.
  map.createPane("grid").style.zIndex = 150;
  const grid = L.layerGroup().addTo(map);
  function drawGraticule() {
    grid.clearLayers();
    const b = map.getBounds();
    // A round step (1, 2 or 5 times a power of ten) with lines at least ~110 px apart.
    const span = Math.max(b.getEast() - b.getWest(), 1e-9);
    const raw = span / Math.max(1, map.getSize().x / 110);
    const pow = Math.pow(10, Math.floor(Math.log10(raw)));
    const step = [1, 2, 5, 10].map((k) => k * pow).find((v) => v >= raw);
    const digits = Math.max(0, -Math.floor(Math.log10(step)));
    const opts = { color: "#c8c8c0", weight: 1, interactive: false, className: "graticule", pane: "grid" };
    const label = (ll, text, anchor) =>
      L.marker(ll, { interactive: false, pane: "grid", icon: L.divIcon({ className: "ston-grid-label", html: text, iconAnchor: anchor }) }).addTo(grid);
    // Labels run along the top and right edges, clear of the controls in the corners
    // (zoom top left, layers top right, scale and readout bottom left, attribution bottom right).
    const size = map.getSize();
    const px = (ll) => map.latLngToContainerPoint(ll);
    for (let x = Math.ceil(b.getWest() / step) * step; x <= b.getEast(); x += step) {
      L.polyline([[b.getSouth(), x], [b.getNorth(), x]], opts).addTo(grid);
      const at = px([b.getNorth(), x]);
      if (at.x > 60 && at.x < size.x - 110) label([b.getNorth(), x], `${x.toFixed(digits)}°`, [-3, -2]);
    }
    for (let y = Math.ceil(b.getSouth() / step) * step; y <= b.getNorth(); y += step) {
      L.polyline([[y, b.getWest()], [y, b.getEast()]], opts).addTo(grid);
      const at = px([y, b.getEast()]);
      if (at.y > 70 && at.y < size.y - 40) label([y, b.getEast()], `${y.toFixed(digits)}°`, [62, 14]);
    }
  }
  map.on("moveend", drawGraticule);
  drawGraticule();

  // Where the cursor is: the page sends lon/lat (EPSG:4326), so that is the request's CRS.
  const Readout = L.Control.extend({
    onAdd: () => { const d = L.DomUtil.create("div", "ston-readout"); d.id = "readout"; d.textContent = "lon, lat (EPSG:4326)"; return d; },
  });
  new Readout({ position: "bottomleft" }).addTo(map);
  map.on("mousemove", (e) => { $("readout").textContent = `${e.latlng.lng.toFixed(6)}, ${e.latlng.lat.toFixed(6)} (EPSG:4326 lon, lat)`; });

  // Data is fitted inside the controls, never under them.
  const FIT = { paddingTopLeft: [56, 28], paddingBottomRight: [70, 56] };
  function fit(layers) {
    const g = L.featureGroup(layers.filter((l) => l.getBounds || l.getLatLng));
    const b = g.getLayers().length ? g.getBounds() : null;
    if (b && b.isValid()) map.fitBounds(b, FIT);
  }

  const state = { route: [], points: [], polygons: [], layerGeo: null, draft: [], tool: null, result: null, frames: [], server: "" };
  const inputLayer = L.layerGroup().addTo(map);
  const serverLayer = L.layerGroup().addTo(map);
  // Panes keep the order, whatever is drawn when: the string at a sweep under the result.
  map.createPane("snap").style.zIndex = 410;
  map.createPane("result").style.zIndex = 420;
  map.createPane("problem").style.zIndex = 430;
  const snapLayer = L.layerGroup().addTo(map);
  const resultLayer = L.layerGroup().addTo(map);
  const errorLayer = L.layerGroup().addTo(map);
  L.control.layers(null, { obstacles: inputLayer, "server layer": serverLayer, "string at a sweep": snapLayer, result: resultLayer }, { position: "topright" }).addTo(map);

  const mode = () => document.querySelector('input[name="mode"]:checked').value;
  function setMode() {
    document.body.classList.remove("mode-tighten", "mode-smooth", "mode-hull", "mode-plan");
    document.body.classList.add(`mode-${mode()}`);
    noteMode();
  }
  // Hull takes the obstacles' vertices only: say so when a route is on the map.
  function noteMode() { $("mode-note").hidden = !(mode() === "hull" && state.route.length); }
  document.querySelectorAll('input[name="mode"]').forEach((r) => r.addEventListener("change", setMode));
  $("speed").addEventListener("input", () => { $("speed-label").textContent = `${$("speed").value} frames/s`; });

  // A server layer as the obstacles: its features in view are drawn, the route only is sent.
  async function listLayers() {
    try {
      const r = await fetch("/v1/layers");
      if (!r.ok) return;
      for (const m of (await r.json()).layers) {
        const o = document.createElement("option");
        o.value = m.name; o.textContent = `${m.name} (${m.features} features)`;
        $("layer").appendChild(o);
      }
    } catch (err) { /* no layers: the picker stays empty */ }
  }
  async function drawServerLayer() {
    serverLayer.clearLayers();
    if (!state.server) return;
    const b = map.getBounds();
    const bbox = [b.getWest(), b.getSouth(), b.getEast(), b.getNorth()].map((v, i) => Math.max(-180 + 90 * (i % 2), Math.min(180 - 90 * (i % 2), v)).toFixed(7)).join(",");
    const r = await fetch(`/v1/layers/${state.server}/features?bbox=${bbox}&limit=5000`);
    if (!r.ok) return;
    L.geoJSON(await r.json(), { style: { color: "#555", weight: 1, fillColor: "#999", fillOpacity: 0.5, className: "ston-server-feature" } }).addTo(serverLayer);
  }
  $("layer").addEventListener("change", async (e) => {
    state.server = e.target.value;
    credit("layer", null);
    if (state.server) {
      const r = await fetch(`/v1/layers/${state.server}`);
      if (r.ok) {
        const meta = await r.json(), bb = meta.bbox;
        credit("layer", meta.attribution ? escape(meta.attribution) : null);
        map.fitBounds([[bb[1], bb[0]], [bb[3], bb[2]]], FIT);
      }
    }
    drawServerLayer();
  });
  map.on("moveend", drawServerLayer);
  listLayers();

  function redrawInput() {
    inputLayer.clearLayers();
    if (state.layerGeo)
      L.geoJSON(state.layerGeo, {
        style: { color: "#555", weight: 1, fillColor: "#999", fillOpacity: 0.5 },
        pointToLayer: (f, ll) => L.circleMarker(ll, { radius: 3, color: "#333", fillOpacity: 1 }),
      }).addTo(inputLayer);
    state.points.forEach((p) => L.circleMarker([p[1], p[0]], { radius: 3, color: "#333", fillOpacity: 1 }).addTo(inputLayer));
    state.polygons.forEach((ring) => L.polygon(ring.map((p) => [p[1], p[0]]), { color: "#555", weight: 1, fillColor: "#999", fillOpacity: 0.5 }).addTo(inputLayer));
    if (state.route.length)
      L.polyline(state.route.map((p) => [p[1], p[0]]), { color: "#1f77b4", weight: 2, dashArray: "6 4", className: "ston-input-route" }).addTo(inputLayer);
    if (state.draft.length)
      L.polyline(state.draft.map((p) => [p[1], p[0]]), { color: "#555", weight: 1, dashArray: "2 3" }).addTo(inputLayer);
    noteMode();
  }

  function setTool(tool) {
    if (state.tool === "polygon" && tool !== "polygon") finishPolygon();
    state.tool = state.tool === tool ? null : tool;
    document.querySelectorAll("[data-tool]").forEach((b) => b.classList.toggle("active", b.dataset.tool === state.tool));
    $("finish").disabled = state.tool !== "polygon";
    $("hint").textContent = {
      route: "Click to add route vertices.",
      point: "Click to add point obstacles.",
      polygon: "Click the corners, then Finish.",
    }[state.tool] || "Pick a tool, then click on the map.";
  }
  function finishPolygon() {
    if (state.draft.length >= 3) state.polygons.push([...state.draft, state.draft[0]]);
    state.draft = [];
    redrawInput();
  }
  document.querySelectorAll("[data-tool]").forEach((b) => b.addEventListener("click", () => setTool(b.dataset.tool)));
  $("finish").addEventListener("click", finishPolygon);
  // What a run is asked for, back to its defaults: a new file or Clear starts afresh.
  function resetOptions(m) {
    document.querySelector(`input[name="mode"][value="${m}"]`).checked = true;
    $("opt-schedule").value = "fast";
    for (const k of ["clearance_m", "epsilon", "deadline_ms"]) $(`opt-${k}`).value = "";
    $("opt-alternatives").value = 3;
    $("speed").value = 30; $("speed").dispatchEvent(new Event("input"));
    setMode();
  }
  $("clear").addEventListener("click", () => {
    Object.assign(state, { route: [], points: [], polygons: [], layerGeo: null, draft: [], server: "" });
    $("example").value = ""; $("layer").value = ""; $("file").value = "";
    credit("example", null); credit("layer", null);
    serverLayer.clearLayers();
    clearResult();
    showErrors(null);
    resetOptions("tighten");
    redrawInput();
  });
  map.on("click", (e) => {
    const p = [e.latlng.lng, e.latlng.lat];
    if (state.tool === "route" && mode() === "plan") state.route = state.route.length === 1 ? [state.route[0], p] : [p];  // from, then to
    else if (state.tool === "route") state.route.push(p);
    else if (state.tool === "point") state.points.push(p);
    else if (state.tool === "polygon") state.draft.push(p);
    else return;
    redrawInput();
  });

  // Loading GeoJSON: a LineString becomes the route, everything else obstacles.
  function lineOf(obj) {
    if (!obj) return null;
    if (obj.type === "LineString") return obj.coordinates;
    if (obj.type === "Feature") return lineOf(obj.geometry);
    if (obj.type === "FeatureCollection")
      for (const f of obj.features || []) { const l = lineOf(f); if (l) return l; }
    return null;
  }
  function withoutLine(obj) {
    if (obj && obj.type === "FeatureCollection")
      return { ...obj, features: (obj.features || []).filter((f) => !lineOf(f)) };
    return lineOf(obj) ? null : obj;
  }
  function load(obj, role) {
    if (role === "route" || (!role && lineOf(obj) && !withoutLine(obj))) state.route = lineOf(obj).map((p) => p.slice(0, 2));
    else {
      const line = lineOf(obj);
      if (line && role !== "obstacles") state.route = line.map((p) => p.slice(0, 2));
      state.layerGeo = withoutLine(obj) || obj;
    }
    redrawInput();
    const b = L.geoJSON(obj).getBounds();
    if (b.isValid()) map.fitBounds(b, FIT);
  }
  // Examples cut from open data carry their licence's attribution while they are on the map.
  // A server layer's carries the credit line stored with it at import, shown as plain text.
  const ATTRIBUTION = { "osm-finland": '&copy; <a href="https://www.openstreetmap.org/copyright">OpenStreetMap</a> contributors (ODbL)' };
  const shown = {};
  const escape = (t) => t.replace(/[&<>"']/g, (c) => `&#${c.charCodeAt(0)};`);
  function credit(slot, html) {
    if (shown[slot]) map.attributionControl.removeAttribution(shown[slot]);
    shown[slot] = html;
    if (html) map.attributionControl.addAttribution(html);
  }
  function attribute(name) { credit("example", ATTRIBUTION[name] || null); }
  async function loadExample(name) {
    clearResult();
    showErrors(null);
    attribute(name);
    Object.assign(state, { route: [], points: [], polygons: [], layerGeo: null });
    if (name === "hull") {
      load(await (await fetch(`/examples/hull/points.geojson`)).json(), "obstacles");
      resetOptions("hull");
      return;
    }
    load(await (await fetch(`/examples/${name}/obstacles.geojson`)).json(), "obstacles");
    load(await (await fetch(`/examples/${name}/route.geojson`)).json(), "route");
    resetOptions("tighten");
  }
  $("example").addEventListener("change", (e) => e.target.value && loadExample(e.target.value));
  function readFile(file) {
    file.text().then((t) => {
      showErrors(null);
      clearResult();
      $("example").value = "";
      credit("example", null);
      Object.assign(state, { route: [], points: [], polygons: [], layerGeo: null, draft: [] });
      resetOptions("tighten");
      let obj;
      try { obj = JSON.parse(t); }
      catch (err) { $("err-general").textContent = `${file.name}: not valid GeoJSON (${err.message})`; return; }
      const why = inLonLat(obj);
      if (why) { $("err-general").textContent = `${file.name}: ${why}`; return; }
      load(obj);
    });
  }
  // A dropped file in lon/lat, as the page draws and sends it: GeoJSON is WGS 84 (RFC 7946), but
  // QGIS and GDAL write other CRSs with the 2008 "crs" member.  Web Mercator is taken to lon/lat
  // here (Leaflet's own projection); any other CRS is refused, named.  Undefined when done, else why not.
  const MERCATOR = /^(urn:ogc:def:crs:EPSG::|EPSG:)(3857|900913|3785|102100|102113)$/i;
  const LONLAT = /^(urn:ogc:def:crs:OGC:1\.3:CRS84|urn:ogc:def:crs:EPSG::4326|EPSG:4326|CRS84|OGC:CRS84)$/i;
  function eachPosition(g, fn) {
    if (!g || typeof g !== "object") return;
    if (g.type === "FeatureCollection") (g.features || []).forEach((f) => eachPosition(f, fn));
    else if (g.type === "Feature") eachPosition(g.geometry, fn);
    else if (g.type === "GeometryCollection") (g.geometries || []).forEach((x) => eachPosition(x, fn));
    else if (Array.isArray(g.coordinates)) {
      const walk = (c) => (typeof c[0] === "number" ? fn(c) : c.forEach(walk));
      walk(g.coordinates);
    }
  }
  function inLonLat(obj) {
    const name = obj && obj.crs && obj.crs.properties && String(obj.crs.properties.name || "");
    if (name && MERCATOR.test(name)) {
      eachPosition(obj, (c) => {
        const ll = L.Projection.SphericalMercator.unproject(L.point(c[0], c[1]));
        c[0] = ll.lng;
        c[1] = ll.lat;
      });
      delete obj.crs;
      return undefined;
    }
    if (name && !LONLAT.test(name)) {
      return `its crs is ${name}, and the page draws WGS 84 lon/lat (or Web Mercator, EPSG:3857): ` +
        "save it in one of them (ogr2ogr -t_srs EPSG:4326), or send it to the API with its crs";
    }
    let far = null;
    eachPosition(obj, (c) => { if (!far && (Math.abs(c[0]) > 180 || Math.abs(c[1]) > 90)) far = c; });
    if (far) {
      return `the position [${far[0]}, ${far[1]}] is not longitude and latitude, and the file names no crs: ` +
        "GeoJSON is WGS 84 lon/lat; save it so (ogr2ogr -t_srs EPSG:4326), or send it to the API with its crs";
    }
    if (name) delete obj.crs;
    return undefined;
  }
  $("file").addEventListener("change", (e) => e.target.files[0] && readFile(e.target.files[0]));
  const drop = $("drop");
  ["dragenter", "dragover"].forEach((t) => drop.addEventListener(t, (e) => { e.preventDefault(); drop.classList.add("over"); }));
  ["dragleave", "drop"].forEach((t) => drop.addEventListener(t, (e) => { e.preventDefault(); drop.classList.remove("over"); }));
  drop.addEventListener("drop", (e) => e.dataTransfer.files[0] && readFile(e.dataTransfer.files[0]));

  function obstacles() {
    const feats = [];
    if (state.layerGeo) {
      if (state.layerGeo.type === "FeatureCollection") feats.push(...state.layerGeo.features);
      else if (state.layerGeo.type === "Feature") feats.push(state.layerGeo);
      else feats.push({ type: "Feature", properties: {}, geometry: state.layerGeo });
    }
    state.points.forEach((p) => feats.push({ type: "Feature", properties: {}, geometry: { type: "Point", coordinates: p } }));
    state.polygons.forEach((r) => feats.push({ type: "Feature", properties: {}, geometry: { type: "Polygon", coordinates: [r] } }));
    return { type: "FeatureCollection", features: feats };
  }

  // Errors: each problem+json pointer is shown next to the input it concerns.
  function showErrors(problem) {
    document.querySelectorAll(".error").forEach((el) => (el.textContent = ""));
    errorLayer.clearLayers();
    if (!problem) return;
    highlight(problem);
    const errs = problem.errors && problem.errors.length ? problem.errors : [{ pointer: "", message: problem.detail }];
    for (const e of errs) {
      const top = (e.pointer || "").split("/")[1] || "";
      const opt = (e.pointer || "").split("/")[2] || "";
      const slot = (top === "options" && $(`err-${opt}`)) || (top === "route" && $("err-route")) ||
        ((top === "obstacles" || top === "points") && $("err-obstacles")) || $("err-general");
      slot.textContent += `${problem.title}: ${e.message}${e.pointer ? ` (at ${e.pointer})` : ""}\n`;
    }
  }

  // The obstacle feature an error names (/obstacles/features/N), outlined on the map.
  function highlight(problem) {
    const feats = state.layerGeo && state.layerGeo.type === "FeatureCollection" ? state.layerGeo.features : [];
    for (const e of problem.errors || []) {
      const m = /^\/(obstacles|points)\/features\/(\d+)/.exec(e.pointer || "");
      const f = m && feats[Number(m[2])];
      if (f) L.geoJSON(f, { pane: "problem", style: { color: "#ff7f0e", weight: 4, fillOpacity: 0.2, className: "ston-error-feature" } }).addTo(errorLayer);
    }
  }

  function clearResult() {
    resultLayer.clearLayers(); snapLayer.clearLayers(); state.result = null; state.frames = []; $("result").hidden = true; stopPlay();
    $("plan-list").textContent = "";
    document.querySelectorAll("#diagnostics td span, #diagnostics td[id], #details td, #d-warnings").forEach((el) => (el.textContent = ""));
    $("sweep-label").textContent = "";
    drawChart([]);
  }
  function requestObstacles() {
    const inline = obstacles();
    if (!state.server) return inline;
    return inline.features.length ? [inline, { layer: state.server }] : { layer: state.server };
  }

  // RFC 8142 records from a streamed answer: RS, a JSON text, LF.
  async function* records(response) {
    const reader = response.body.getReader(), dec = new TextDecoder();
    let buf = "";
    for (;;) {
      const { value, done } = await reader.read();
      if (done) break;
      buf += dec.decode(value, { stream: true });
      let nl;
      while ((nl = buf.indexOf("\n")) >= 0) {
        const text = buf.slice(0, nl).replace(/^\x1e/, "");
        buf = buf.slice(nl + 1);
        if (text.trim()) yield JSON.parse(text);
      }
    }
  }

  // Plan: from the route's first point to its last, the shortest path and alternatives, each in its
  // own colour; the one picked is drawn over the others and is what Download gives.
  const PLAN_COLOURS = ["#d62728", "#1f77b4", "#2ca02c", "#9467bd", "#ff7f0e"];
  async function plan() {
    if (state.route.length < 2) { $("err-route").textContent = "Plan needs two points: click where to go from and to with Draw route."; return; }
    const options = { alternatives: Number($("opt-alternatives").value) || 3 };
    for (const k of ["epsilon", "deadline_ms"]) { const v = $(`opt-${k}`).value; if (v !== "") options[k] = Number(v); }
    const body = { from: state.route[0], to: state.route[state.route.length - 1], obstacles: requestObstacles(), options };
    if (controller) controller.abort();
    controller = new AbortController();
    $("run").disabled = true; $("busy").hidden = false; showErrors(null); clearResult();
    try {
      const r = await fetch("/v1/route", { method: "POST", headers: { "content-type": "application/json" }, body: JSON.stringify(body), signal: controller.signal });
      const doc = await r.json();
      if (!r.ok) { showErrors(doc); return; }
      showPlan(doc);
    } catch (err) {
      if (err.name !== "AbortError") showErrors({ title: "Request failed", detail: String(err) });
    } finally {
      $("run").disabled = false; $("busy").hidden = true;
    }
  }
  function showPlan(doc) {
    state.result = doc;
    const list = $("plan-list");
    list.textContent = "";
    const lines = doc.features.map((f, k) =>
      L.geoJSON(f, { pane: "result", style: { color: PLAN_COLOURS[k % PLAN_COLOURS.length], weight: 3, opacity: 0.85, className: `ston-plan-path ston-plan-${k + 1}` } }).addTo(resultLayer));
    function pick(k) {
      lines.forEach((l, j) => l.setStyle({ weight: j === k ? 6 : 3, opacity: j === k ? 1 : 0.6 }));
      lines[k].bringToFront();
      list.querySelectorAll("li").forEach((li, j) => li.classList.toggle("picked", j === k));
      const f = doc.features[k], d = f.properties.diagnostics;
      $("d-bends").textContent = `${Math.max(0, f.properties.bends.length - 2)}`;
      $("d-sweeps").textContent = `${d.sweeps}`;
      $("d-stop").textContent = d.stop_reason;
      $("d-elapsed").textContent = `${doc.diagnostics.elapsed_ms.total.toFixed(1)} ms`;
      $("d-warnings").textContent = [...doc.diagnostics.warnings, ...(doc.diagnostics.proven ? [] : ["the corridor searched is not proven big enough: a shorter path may lie outside it"])].join("\n");
      $("download").href = URL.createObjectURL(new Blob([JSON.stringify(f)], { type: "application/geo+json" }));
    }
    doc.features.forEach((f, k) => {
      const p = f.properties;
      const li = document.createElement("li");
      const extra = k ? ` (+${fmt(p.longer_than_best_m)})` : " (shortest)";
      li.innerHTML = `<label><input type="radio" name="plan-pick" value="${k}"${k ? "" : " checked"}><i style="border-color: ${PLAN_COLOURS[k % PLAN_COLOURS.length]}"></i><span class="plan-length"></span></label>`;
      li.querySelector(".plan-length").textContent = fmt(p.length_m) + extra;
      li.querySelector("input").addEventListener("change", () => pick(k));
      list.appendChild(li);
    });
    pick(0);
    $("result").hidden = false;
    fitRoute();
  }

  let controller = null, pacer = null;
  async function run() {
    const m = mode();
    if (m === "plan") return plan();
    const options = {};
    for (const k of ["epsilon", "deadline_ms"].concat(m === "smooth" ? ["clearance_m"] : [])) {
      const v = $(`opt-${k}`).value;
      if (v !== "") options[k] = Number(v);
    }
    if (m === "tighten") options.schedule = $("opt-schedule").value;
    let body;
    if (m === "hull") body = { points: obstacles(), options: { ...options, snapshots: Array.from({ length: 200 }, (_, i) => i) } };
    else body = { route: { type: "LineString", coordinates: state.route }, obstacles: requestObstacles(), options };
    if (controller) controller.abort(); // a run in flight stops on the server too
    clearInterval(pacer);
    controller = new AbortController();
    $("run").disabled = true; $("busy").hidden = false; showErrors(null); clearResult();
    $("sweep-label").dataset.live = "0";
    const live = m !== "hull";
    try {
      const r = await fetch(`/v1/${m}`, {
        method: "POST",
        headers: { "content-type": "application/json", accept: live ? "application/geo+json-seq" : "application/geo+json" },
        body: JSON.stringify(body),
        signal: controller.signal,
      });
      if (!r.ok) { showErrors(await r.json()); return; }
      if (!live) { const doc = await r.json(); showResult(doc, m, (doc.properties.diagnostics.snapshots || []).map((x) => ({ ...x, length_m: null }))); return; }
      // Frames are drawn at the chosen speed as they come, so a fast run can still be watched.
      const frames = [{ sweep: 0, coordinates: state.route, length_m: null }];
      let shown = 0, answer = null;
      $("result").hidden = false; // the sweep and the chart show as it runs; the numbers come with the answer
      const finish = new Promise((resolve) => {
        clearInterval(pacer);
        pacer = setInterval(() => {
          if (shown + 1 < frames.length) {
            shown += 1;
            drawFrame(frames[shown], m, true);
            drawChart(frames.slice(1, shown + 1).map((f) => f.length_m));
          } else if (answer) { clearInterval(pacer); resolve(); }
        }, 1000 / Number($("speed").value));
      });
      for await (const rec of records(r)) {
        if (rec.properties && rec.properties.problem) { clearInterval(pacer); showErrors(rec.properties.problem); return; }
        if (rec.properties && rec.properties.diagnostics) { answer = rec; break; }
        frames.push({ sweep: rec.properties.sweep, coordinates: rec.geometry.coordinates, length_m: rec.properties.length_m });
        $("sweep-label").dataset.frames = String(frames.length - 1);
      }
      if (!answer) { clearInterval(pacer); return; }
      await finish;
      showResult(answer, m, frames);
    } catch (err) {
      if (err.name !== "AbortError") showErrors({ title: "Request failed", detail: String(err) });
    } finally {
      $("run").disabled = false; $("busy").hidden = true;
    }
  }
  $("run").addEventListener("click", run);
  window.addEventListener("pagehide", () => controller && controller.abort());

  function ordinal(n) {
    const tens = n % 100, ones = n % 10;
    const suffix = tens >= 11 && tens <= 13 ? "th" : ({ 1: "st", 2: "nd", 3: "rd" })[ones] || "th";
    return `${n}${suffix}`;
  }
  const fmt = (m) => (m >= 1000 ? `${(m / 1000).toFixed(3)} km` : `${m.toFixed(2)} m`);
  const fmtArea = (a) => (a >= 1e6 ? `${(a / 1e6).toFixed(3)} km²` : `${a.toFixed(1)} m²`);
  function showResult(doc, m, frames) {
    state.result = doc;
    state.frames = frames;
    resultLayer.clearLayers();
    L.geoJSON(doc, { pane: "result", style: { color: "#d62728", weight: 4, className: "ston-result", fill: m === "hull", fillOpacity: 0.1 } }).addTo(resultLayer);
    const p = doc.properties, d = p.diagnostics;
    if (m === "hull") {
      $("d-points").textContent = `${d.input_points} points`;
      $("d-vertices").textContent = `${d.vertices} vertices`;
      $("d-area").textContent = fmtArea(p.area_m2);
      $("d-perimeter").textContent = fmt(p.perimeter_m);
    } else {
      $("d-before").textContent = fmt(p.input_length_m);
      $("d-after").textContent = fmt(p.length_m);
    }
    if (m !== "hull") $("d-bends").textContent = `${Math.max(0, (p.bends || []).length - 2)}`;
    $("d-sweeps").textContent = `${d.sweeps}` + (d.stream && d.stream.every > 1 ? ` (shown: every ${ordinal(d.stream.every)} at the end)` : "");
    const pr = d.processors;
    $("d-processors").textContent = `${pr.initial} points at the start, ${pr.final} at the end (${pr.inserted} added, ${pr.deleted} removed)`;
    $("d-elapsed").textContent = `${d.elapsed_ms.total.toFixed(1)} ms`;
    $("d-solve").textContent = `${d.elapsed_ms.solve.toFixed(1)} ms of it solving`;
    $("d-stop").textContent = d.stop_reason;
    $("d-warnings").textContent = d.warnings.join("\n");
    $("sweep").max = Math.max(frames.length - 1, 0);
    $("sweep").value = $("sweep").max;
    showSnapshot();
    drawChart(d.length_history_m);
    $("download").href = URL.createObjectURL(new Blob([JSON.stringify(doc)], { type: "application/geo+json" }));
    $("result").hidden = false;
    fitRoute();
  }
  // After a run: the route and its result fill the map; a button shows every obstacle.
  function routeLayers() {
    return [...inputLayer.getLayers().filter((l) => l.options && l.options.className === "ston-input-route"), ...resultLayer.getLayers(), ...errorLayer.getLayers()];
  }
  function fitRoute() { fit(state.route.length || state.result ? routeLayers() : inputLayer.getLayers()); }
  $("fit-route").addEventListener("click", fitRoute);
  $("fit-all").addEventListener("click", () => fit([...inputLayer.getLayers(), ...serverLayer.getLayers(), ...resultLayer.getLayers()]));

  function drawFrame(f, m, live) {
    snapLayer.clearLayers();
    if (!f || !f.coordinates || !f.coordinates.length) return;
    const ll = f.coordinates.map((c) => [c[1], c[0]]);
    if (m === "hull") ll.push(ll[0]);
    L.polyline(ll, { color: "#2ca02c", weight: 2, opacity: 0.7, className: "ston-snapshot", pane: "snap" }).addTo(snapLayer);
    $("sweep-label").textContent = `sweep ${f.sweep}${live ? " (live)" : ""}`;
    if (live) $("sweep-label").dataset.live = String(Number($("sweep-label").dataset.live || 0) + 1);
  }

  function showSnapshot() {
    const f = state.frames[Number($("sweep").value)];
    drawFrame(f, mode(), false);
    if (state.result && f) drawChart(state.result.properties.diagnostics.length_history_m, f.sweep);
  }
  $("sweep").addEventListener("input", showSnapshot);

  let timer = null;
  function playing(on) {
    $("play").dataset.state = on ? "playing" : "paused";
    $("play").setAttribute("aria-label", on ? "pause" : "play the sweeps");
  }
  function stopPlay() { if (timer) clearInterval(timer); timer = null; playing(false); }
  $("play").addEventListener("click", () => {
    if (timer) return stopPlay();
    const max = Number($("sweep").max);
    if (Number($("sweep").value) >= max) $("sweep").value = 0;
    playing(true);
    showSnapshot();
    timer = setInterval(() => {
      const v = Number($("sweep").value) + 1;
      if (v > max) return stopPlay();
      $("sweep").value = v;
      showSnapshot();
    }, 1000 / Number($("speed").value));
  });

  function drawChart(hist, mark) {
    const c = $("chart"), g = c.getContext("2d");
    g.clearRect(0, 0, c.width, c.height);
    if (!hist || hist.length < 1) return;
    const lo = Math.min(...hist), hi = Math.max(...hist), n = Math.max(hist.length - 1, 1);
    const X = (i) => 30 + (i / n) * (c.width - 40), Y = (v) => c.height - 18 - ((v - lo) / (hi - lo || 1)) * (c.height - 30);
    g.strokeStyle = "#999"; g.beginPath(); g.moveTo(30, 8); g.lineTo(30, c.height - 18); g.lineTo(c.width - 8, c.height - 18); g.stroke();
    g.strokeStyle = "#d62728"; g.beginPath();
    hist.forEach((v, i) => (i ? g.lineTo(X(i), Y(v)) : g.moveTo(X(i), Y(v))));
    g.stroke();
    g.fillStyle = "#333"; g.font = "10px sans-serif";
    g.fillText(`length (m) ${lo.toFixed(1)}–${hi.toFixed(1)}`, 34, 12); g.fillText("sweep", c.width - 40, c.height - 4);
    if (mark !== undefined && mark <= n) { g.fillStyle = "#2a2"; g.fillRect(X(mark) - 1, 8, 2, c.height - 26); }
  }
})();
