/* The STON map page: draw or load a route and obstacles, run the service, play the sweeps. */
(function () {
  "use strict";
  const $ = (id) => document.getElementById(id);
  const map = L.map("map", { zoomSnap: 0.25 }).setView([52.5167, 13.39], 17);
  const tileUrl = document.body.dataset.tileUrl;
  if (tileUrl && tileUrl.indexOf("{{") < 0) L.tileLayer(tileUrl, { maxZoom: 22 }).addTo(map);

  // A graticule, since no tile server may be reachable.
  const grid = L.layerGroup().addTo(map);
  function drawGraticule() {
    grid.clearLayers();
    const b = map.getBounds();
    const span = Math.max(b.getEast() - b.getWest(), 1e-9);
    let step = Math.pow(10, Math.floor(Math.log10(span / 8)));
    if (span / step > 16) step *= 2;
    const opts = { color: "#c8c8c0", weight: 1, interactive: false, className: "graticule" };
    for (let x = Math.floor(b.getWest() / step) * step; x <= b.getEast(); x += step)
      L.polyline([[b.getSouth(), x], [b.getNorth(), x]], opts).addTo(grid);
    for (let y = Math.floor(b.getSouth() / step) * step; y <= b.getNorth(); y += step)
      L.polyline([[y, b.getWest()], [y, b.getEast()]], opts).addTo(grid);
  }
  map.on("moveend", drawGraticule);
  drawGraticule();

  const state = { route: [], points: [], polygons: [], layerGeo: null, draft: [], tool: null, result: null };
  const inputLayer = L.layerGroup().addTo(map);
  const resultLayer = L.layerGroup().addTo(map);
  const snapLayer = L.layerGroup().addTo(map);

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
  $("clear").addEventListener("click", () => {
    Object.assign(state, { route: [], points: [], polygons: [], layerGeo: null, draft: [] });
    clearResult();
    redrawInput();
  });
  map.on("click", (e) => {
    const p = [e.latlng.lng, e.latlng.lat];
    if (state.tool === "route") state.route.push(p);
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
    if (b.isValid()) map.fitBounds(b.pad(0.1));
  }
  async function loadExample(name) {
    clearResult();
    Object.assign(state, { route: [], points: [], polygons: [], layerGeo: null });
    if (name === "hull") {
      load(await (await fetch(`/examples/hull/points.geojson`)).json(), "obstacles");
      document.querySelector('input[value="hull"]').checked = true;
      return;
    }
    load(await (await fetch(`/examples/${name}/obstacles.geojson`)).json(), "obstacles");
    load(await (await fetch(`/examples/${name}/route.geojson`)).json(), "route");
    document.querySelector('input[value="tighten"]').checked = true;
  }
  $("example").addEventListener("change", (e) => e.target.value && loadExample(e.target.value));
  function readFile(file) {
    file.text().then((t) => {
      try { load(JSON.parse(t)); showErrors(null); }
      catch (err) { $("err-general").textContent = `${file.name}: not valid GeoJSON (${err.message})`; }
    });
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
    if (!problem) return;
    const errs = problem.errors && problem.errors.length ? problem.errors : [{ pointer: "", message: problem.detail }];
    for (const e of errs) {
      const top = (e.pointer || "").split("/")[1] || "";
      const opt = (e.pointer || "").split("/")[2] || "";
      const slot = (top === "options" && $(`err-${opt}`)) || (top === "route" && $("err-route")) ||
        ((top === "obstacles" || top === "points") && $("err-obstacles")) || $("err-general");
      slot.textContent += `${problem.title}: ${e.message}${e.pointer ? ` (at ${e.pointer})` : ""}\n`;
    }
  }

  function clearResult() {
    resultLayer.clearLayers(); snapLayer.clearLayers(); state.result = null; $("result").hidden = true; stopPlay();
  }
  const fmt = (m) => (m >= 1000 ? `${(m / 1000).toFixed(3)} km` : `${m.toFixed(2)} m`);

  async function run() {
    const mode = document.querySelector('input[name="mode"]:checked').value;
    const options = { snapshots: Array.from({ length: 200 }, (_, i) => i) };
    for (const k of ["epsilon", "deadline_ms"].concat(mode === "smooth" ? ["clearance_m"] : [])) {
      const v = $(`opt-${k}`).value;
      if (v !== "") options[k] = Number(v);
    }
    let body;
    if (mode === "hull") body = { points: obstacles(), options };
    else body = { route: { type: "LineString", coordinates: state.route }, obstacles: obstacles(), options };
    $("run").disabled = true; $("busy").hidden = false; showErrors(null);
    try {
      const r = await fetch(`/v1/${mode}`, { method: "POST", headers: { "content-type": "application/json" }, body: JSON.stringify(body) });
      const doc = await r.json();
      if (!r.ok) { clearResult(); showErrors(doc); return; }
      showResult(doc, mode);
    } catch (err) {
      showErrors({ title: "Request failed", detail: String(err) });
    } finally {
      $("run").disabled = false; $("busy").hidden = true;
    }
  }
  $("run").addEventListener("click", run);

  function showResult(doc, mode) {
    clearResult();
    state.result = doc;
    L.geoJSON(doc, { style: { color: "#d62728", weight: 3, className: "ston-result", fill: mode === "hull", fillOpacity: 0.1 } }).addTo(resultLayer);
    const p = doc.properties, d = p.diagnostics;
    $("d-before").textContent = mode === "hull" ? `${d.input_points} points` : fmt(p.input_length_m);
    $("d-after").textContent = mode === "hull" ? `area ${p.area_m2.toFixed(1)} m², perimeter ${fmt(p.perimeter_m)}` : fmt(p.length_m);
    $("d-sweeps").textContent = d.sweeps;
    $("d-processors").textContent = `${d.processors.initial} → ${d.processors.final} (+${d.processors.inserted} −${d.processors.deleted})`;
    $("d-elapsed").textContent = `${d.elapsed_ms.total.toFixed(1)} ms (solve ${d.elapsed_ms.solve.toFixed(1)} ms)`;
    $("d-stop").textContent = d.stop_reason + (d.warnings.length ? ` — ${d.warnings.join("; ")}` : "");
    const snaps = d.snapshots || [];
    $("sweep").max = Math.max(snaps.length - 1, 0);
    $("sweep").value = $("sweep").max;
    showSnapshot();
    drawChart(d.length_history_m);
    $("download").href = URL.createObjectURL(new Blob([JSON.stringify(doc)], { type: "application/geo+json" }));
    $("result").hidden = false;
  }

  function showSnapshot() {
    snapLayer.clearLayers();
    const snaps = (state.result && state.result.properties.diagnostics.snapshots) || [];
    const s = snaps[Number($("sweep").value)];
    if (!s) return;
    const ll = s.coordinates.map((c) => [c[1], c[0]]);
    if (document.querySelector('input[name="mode"]:checked').value === "hull") ll.push(ll[0]);
    L.polyline(ll, { color: "#2a2", weight: 2, className: "ston-snapshot" }).addTo(snapLayer);
    $("sweep-label").textContent = `sweep ${s.sweep}`;
    drawChart(state.result.properties.diagnostics.length_history_m, s.sweep);
  }
  $("sweep").addEventListener("input", showSnapshot);

  let timer = null;
  function stopPlay() { if (timer) clearInterval(timer); timer = null; $("play").textContent = "▶"; }
  $("play").addEventListener("click", () => {
    if (timer) return stopPlay();
    const max = Number($("sweep").max);
    if (Number($("sweep").value) >= max) $("sweep").value = 0;
    $("play").textContent = "⏸";
    showSnapshot();
    timer = setInterval(() => {
      const v = Number($("sweep").value) + 1;
      if (v > max) return stopPlay();
      $("sweep").value = v;
      showSnapshot();
    }, 350);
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
    g.fillText("length", 2, 12); g.fillText("sweep", c.width - 40, c.height - 4);
    if (mark !== undefined && mark <= n) { g.fillStyle = "#2a2"; g.fillRect(X(mark) - 1, 8, 2, c.height - 26); }
  }
})();
