// Draw to plan: the search area (with holes) and no-fly zones drawn and edited on the map
// with Leaflet-Geoman (vendored), a launch point, the fleet, budgets, camera and planner
// in a form; Preview creates the mission (planned, not flying) and shows its waypoints and
// routes; Fly starts it. The drawing is imported from and exported to GeoJSON and KML.

import { kml as kmlToGeoJSON } from "./vendor/togeojson/togeojson.es.mjs";

const L = window.L;
const STYLE = {
  area: { color: "#1d4ed8", weight: 3, fillColor: "#3b82f6", fillOpacity: 0.15 },
  zone: { color: "#b91c1c", weight: 3, dashArray: "6 4", fillColor: "#ef4444", fillOpacity: 0.25 },
};
const LABEL = { area: "search area", zone: "no-fly zone" };
const $ = (id) => document.getElementById(id);

/** Waypoint spacing from the camera: footprint 2 h tan(hfov / 2), less the overlap.
 * The same formula as swarmsearch.geo.camera_spacing (the server takes the spacing). */
export function cameraSpacing(altitude, hfov, overlap) {
  return 2 * altitude * Math.tan((hfov * Math.PI) / 360) * (1 - overlap / 100);
}

function roleOf(props) {
  const p = props || {};
  if (p.role === "zone" || p.role === "area" || p.role === "launch") return p.role;
  const name = `${p.name || ""} ${p.description || ""}`;
  if (/launch|home|start/i.test(name) && !/area/i.test(name)) return "launch";
  return /no.?fly|zone|exclu|nfz|restrict/i.test(name) ? "zone" : "area";
}

function kmlRing(ring) {
  return `<LinearRing><coordinates>${ring.map(([lon, lat]) => `${lon.toFixed(8)},${lat.toFixed(8)},0`).join(" ")}</coordinates></LinearRing>`;
}

function xmlEscape(s) {
  return String(s).replace(/[<>&"']/g, (c) => ({ "<": "&lt;", ">": "&gt;", "&": "&amp;", '"': "&quot;", "'": "&apos;" })[c]);
}

export class PlanTool {
  /**
   * @param {import("./map.js").MapView} view
   * @param {object} hooks {api, guarded, showMessage, errorText, setClickMode, onCreated(st), onStart(mid), onToggle(active), saveBlob}
   */
  constructor(view, hooks) {
    this.view = view;
    this.h = hooks;
    this.active = false;
    this.role = "area";
    this.launch = null;
    this.previewId = null;
    this.group = L.featureGroup();
    view.extra.push(this.group);
    view.onRecreate = (map) => this._attach(map);
    this._attach(view.map);
    this._bind();
    this._spacing();
  }

  get map() {
    return this.view.map;
  }

  _attach(map) {
    this.group.addTo(map);
    map.pm.setGlobalOptions({ layerGroup: this.group, allowSelfIntersection: false, snappable: true });
    map.on("pm:create", (e) => this._created(e.layer));
    map.on("pm:cut", (e) => {
      e.layer.role = (e.originalLayer && e.originalLayer.role) || "area";
      e.layer.setStyle(STYLE[e.layer.role]);
      if (!this.group.hasLayer(e.layer)) this.group.addLayer(e.layer);
      if (e.originalLayer) this.group.removeLayer(e.originalLayer);
      this._changed();
    });
    map.on("pm:remove", (e) => {
      this.group.removeLayer(e.layer);
      if (e.layer === this.launch) this.launch = null;
      this._changed();
    });
    map.on("pm:drawend", () => this._mode(""));
  }

  _created(layer) {
    layer.role = this.role;
    layer.setStyle(STYLE[this.role]);
    layer.on("pm:edit", () => this._changed());
    if (!this.group.hasLayer(layer)) this.group.addLayer(layer);
    this._changed();
  }

  _bind() {
    $("plan-btn").addEventListener("click", () => this.toggle());
    $("p-close").addEventListener("click", () => this.toggle(false));
    $("p-draw-area").addEventListener("click", () => this.draw("area"));
    $("p-draw-zone").addEventListener("click", () => this.draw("zone"));
    $("p-cut").addEventListener("click", () => this.cut());
    $("p-launch-btn").addEventListener("click", () => {
      this._mode("launch");
      this.h.setClickMode("launch");
    });
    $("p-edit").addEventListener("click", () => {
      this._stop();
      this.map.pm.toggleGlobalEditMode({ layerGroup: this.group });
      this._mode(this.map.pm.globalEditModeEnabled() ? "edit" : "");
    });
    $("p-delete").addEventListener("click", () => {
      this._stop();
      this.map.pm.toggleGlobalRemovalMode();
      this._mode(this.map.pm.globalRemovalModeEnabled() ? "delete" : "");
    });
    $("p-clear").addEventListener("click", () => {
      this._stop();
      this.group.clearLayers();
      this.launch = null;
      this._changed();
    });
    $("p-launch").addEventListener("change", () => {
      const ll = this._parseLaunch();
      if (!ll) return;
      this.setLaunch(ll, false);
      this.map.setView(ll, Math.max(this.map.getZoom(), 15), { animate: false });
    });
    ["p-altitude", "p-hfov", "p-overlap"].forEach((id) => $(id).addEventListener("input", () => this._spacing()));
    $("p-spacing").addEventListener("input", () => { $("p-spacing").dataset.manual = "yes"; });
    $("p-import").addEventListener("change", () => this.h.guarded(() => this.importFile($("p-import").files[0]), "Import"));
    $("p-export-geojson").addEventListener("click", () => this.exportAs("geojson"));
    $("p-export-kml").addEventListener("click", () => this.exportAs("kml"));
    $("plan-form").addEventListener("submit", (ev) => {
      ev.preventDefault();
      this.preview();
    });
    $("p-fly").addEventListener("click", () => this.fly());
  }

  toggle(on = !this.active) {
    this.active = on;
    $("plan-panel").hidden = !on;
    $("plan-btn").setAttribute("aria-pressed", on ? "true" : "false");
    document.body.dataset.planning = on ? "yes" : "no";
    if (!on) this._stop();
    this.view.ensureGeo(on ? true : this.view.geo);
    this.h.onToggle(on);
    if (on) {
      if (this.group.getLayers().length) this.map.fitBounds(this.group.getBounds(), { padding: [30, 30] });
      $("p-draw-area").focus();
    }
  }

  _stop() {
    const pm = this.map.pm;
    pm.disableDraw();
    if (pm.globalEditModeEnabled()) pm.disableGlobalEditMode();
    if (pm.globalRemovalModeEnabled()) pm.disableGlobalRemovalMode();
    if (pm.globalCutModeEnabled && pm.globalCutModeEnabled()) pm.disableGlobalCutMode();
    this.h.setClickMode(null);
    this._mode("");
  }

  _mode(m) {
    $("plan-panel").dataset.mode = m;
    document.querySelectorAll("#plan-panel [data-mode-btn]").forEach((b) => b.setAttribute("aria-pressed", b.dataset.modeBtn === m ? "true" : "false"));
    const hint = {
      area: "Click the corners of the search area; click the first corner again to close it.",
      zone: "Click the corners of the no-fly zone; click the first corner again to close it.",
      cut: "Click the corners of the hole inside the search area; click the first corner again.",
      launch: "Click the map at the launch point.",
      edit: "Drag the corners to change the shapes; press Edit shapes again when done.",
      delete: "Click a shape to delete it; press Delete shape again when done.",
    }[m];
    $("p-hint").textContent = hint || "";
  }

  draw(role) {
    this._stop();
    this.role = role;
    this.map.pm.enableDraw("Polygon", { pathOptions: STYLE[role], templineStyle: { color: STYLE[role].color }, hintlineStyle: { color: STYLE[role].color, dashArray: "5 5" } });
    this._mode(role);
  }

  cut() {
    this._stop();
    const areas = this.layers("area");
    if (!areas.length) {
      this.h.showMessage("Cut a hole: draw the search area first");
      return;
    }
    this.map.pm.enableGlobalCutMode({ layersToCut: areas, allowSelfIntersection: false });
    this._mode("cut");
  }

  layers(role) {
    return this.group.getLayers().filter((l) => l.role === role && l !== this.launch);
  }

  setLaunch(ll, updateText = true) {
    if (!this.launch) {
      const icon = L.divIcon({ className: "launch-icon", html: '<span class="launch-mk plan" title="launch">H</span>', iconSize: [0, 0] });
      this.launch = L.marker(ll, { icon, draggable: true, pmIgnore: true, title: "launch point (drag to move)" });
      this.launch.role = "launch";
      this.launch.on("dragend", () => this._launchText());
      this.group.addLayer(this.launch);
    } else {
      this.launch.setLatLng(ll);
    }
    if (updateText) this._launchText();
    this._mode("");
    this._changed();
  }

  _launchText() {
    const ll = this.launch.getLatLng();
    $("p-launch").value = `${ll.lat.toFixed(6)}, ${ll.lng.toFixed(6)}`;
  }

  _parseLaunch() {
    const parts = $("p-launch").value.split(",").map((v) => Number(v.trim()));
    if (parts.length !== 2 || parts.some((v) => !isFinite(v)) || Math.abs(parts[0]) > 90 || Math.abs(parts[1]) > 180) return null;
    return L.latLng(parts[0], parts[1]);
  }

  _spacing() {
    if ($("p-spacing").dataset.manual === "yes") return;
    const s = cameraSpacing(Number($("p-altitude").value), Number($("p-hfov").value), Number($("p-overlap").value));
    if (isFinite(s) && s > 0) $("p-spacing").value = s.toFixed(1);
  }

  _changed() {
    const areas = this.layers("area");
    const holes = areas.reduce((n, l) => n + this._polys(l).reduce((m, rings) => m + rings.length - 1, 0), 0);
    const zones = this.layers("zone").length;
    const el = $("p-summary");
    el.dataset.areas = String(areas.length);
    el.dataset.holes = String(holes);
    el.dataset.zones = String(zones);
    el.textContent = `${areas.length} search area${areas.length === 1 ? "" : "s"}, ${holes} hole${holes === 1 ? "" : "s"}, ${zones} no-fly zone${zones === 1 ? "" : "s"}, launch ${this.launch ? "set" : "not set"}`;
  }

  /** [[outer, hole, ...], ...] in [lon, lat] of a polygon layer. */
  _polys(layer) {
    const g = layer.toGeoJSON().geometry;
    if (g.type === "Polygon") return [g.coordinates];
    if (g.type === "MultiPolygon") return g.coordinates;
    return [];
  }

  collection(role) {
    return {
      type: "FeatureCollection",
      features: this.layers(role).map((l) => ({ type: "Feature", properties: { role, name: LABEL[role] }, geometry: l.toGeoJSON().geometry })),
    };
  }

  /** The create-mission request of the drawing and the form; throws Error with one clear line. */
  request() {
    const area = this.collection("area");
    if (!area.features.length) throw new Error("Draw the search area first (Draw search area)");
    const ll = this._parseLaunch();
    if (!ll) throw new Error("Launch: set it on the map (Set launch) or type latitude, longitude");
    const num = (id, label, lo, hi) => {
      const v = Number($(id).value);
      if ($(id).value === "" || !isFinite(v) || v < lo || v > hi) throw new Error(`${label}: a number from ${lo} to ${hi}`);
      return v;
    };
    const n = Math.round(num("p-uavs", "UAVs", 1, 50));
    const bmin = num("p-bmin", "Budget min (minutes)", 0.5, 600);
    const bmax = num("p-bmax", "Budget max (minutes)", bmin, 600);
    const body = {
      geojson: area,
      launch: [ll.lat, ll.lng],
      budgets: Array.from({ length: n }, (_, i) => 60 * (n === 1 ? bmax : bmin + ((bmax - bmin) * i) / (n - 1))),
      spacing: num("p-spacing", "Waypoint spacing (m)", 1, 10000),
      altitude: num("p-altitude", "Altitude (m)", 1, 5000),
      speed: num("p-speed", "Speed (m/s)", 0.1, 200),
      planner: $("p-planner").value,
      start: false,
    };
    const zones = this.collection("zone");
    if (zones.features.length) body.exclusions = zones;
    const name = $("p-name").value.trim();
    if (name) body.name = name;
    return body;
  }

  async preview() {
    $("p-error").textContent = "";
    let body;
    try {
      body = this.request();
    } catch (err) {
      $("p-error").textContent = err.message;
      return;
    }
    const btn = $("p-preview");
    btn.disabled = true;
    btn.textContent = "Planning...";
    try {
      const st = await this.h.api("/api/missions", { method: "POST", body });
      this.previewId = st.mission;
      $("p-fly").disabled = false;
      $("p-result").textContent = `Planned: ${st.nodes} waypoints, ${st.uavs.length} UAVs (mission "${st.name}", not flying yet). Check the routes on the map, then Fly.`;
      await this.h.onCreated(st);
    } catch (err) {
      $("p-error").textContent = this.h.errorText(err);
    } finally {
      btn.disabled = false;
      btn.textContent = "Preview plan";
    }
  }

  async fly() {
    if (!this.previewId) return;
    await this.h.onStart(this.previewId);
  }

  async importFile(file) {
    if (!file) return;
    const text = await file.text();
    let fc;
    if (/\.kml$/i.test(file.name) || text.trimStart().startsWith("<")) {
      const doc = new DOMParser().parseFromString(text, "application/xml");
      if (doc.querySelector("parsererror")) throw new Error(`${file.name} is not valid KML`);
      fc = kmlToGeoJSON(doc);
    } else {
      try {
        fc = JSON.parse(text);
      } catch (err) {
        throw new Error(`${file.name} is not valid JSON (${err.message})`);
      }
    }
    const feats = fc.type === "FeatureCollection" ? fc.features : fc.type === "Feature" ? [fc] : [{ type: "Feature", properties: {}, geometry: fc }];
    let added = 0;
    feats.forEach((f) => {
      if (!f || !f.geometry) return;
      const role = roleOf(f.properties);
      const g = f.geometry;
      if (g.type === "Point") {
        if (role === "launch") this.setLaunch(L.latLng(g.coordinates[1], g.coordinates[0]));
        return;
      }
      if (g.type !== "Polygon" && g.type !== "MultiPolygon") return;
      const r = role === "zone" ? "zone" : "area";
      L.geoJSON(g).eachLayer((layer) => {
        layer.role = r;
        layer.setStyle(STYLE[r]);
        layer.on("pm:edit", () => this._changed());
        this.group.addLayer(layer);
        added += 1;
      });
    });
    if (!added) throw new Error(`${file.name}: no Polygon or MultiPolygon found`);
    this.view.ensureGeo(true);
    this.map.fitBounds(this.group.getBounds(), { padding: [30, 30] });
    this._changed();
    this.h.showMessage(`Imported ${added} shape${added === 1 ? "" : "s"} from ${file.name}.`, "info");
  }

  exportAs(fmt) {
    const name = ($("p-name").value.trim() || "search-area").replace(/[^\w.-]+/g, "-");
    const launch = this.launch ? this.launch.getLatLng() : null;
    if (fmt === "geojson") {
      const fc = { type: "FeatureCollection", features: [...this.collection("area").features, ...this.collection("zone").features] };
      if (launch) fc.features.push({ type: "Feature", properties: { role: "launch", name: "launch" }, geometry: { type: "Point", coordinates: [launch.lng, launch.lat] } });
      this.h.saveBlob(new Blob([JSON.stringify(fc, null, 1)], { type: "application/geo+json" }), `${name}.geojson`);
      return;
    }
    // KML written here: a few placemarks (no well-kept writer library in the npm registry
    // is small and maintained; @tmcw/togeojson reads it back)
    const marks = [];
    ["area", "zone"].forEach((role) => {
      this.layers(role).forEach((l) => {
        this._polys(l).forEach((rings) => {
          const inner = rings.slice(1).map((r) => `<innerBoundaryIs>${kmlRing(r)}</innerBoundaryIs>`).join("");
          marks.push(`<Placemark><name>${LABEL[role]}</name><ExtendedData><Data name="role"><value>${role}</value></Data></ExtendedData><Polygon><outerBoundaryIs>${kmlRing(rings[0])}</outerBoundaryIs>${inner}</Polygon></Placemark>`);
        });
      });
    });
    if (launch) marks.push(`<Placemark><name>launch</name><ExtendedData><Data name="role"><value>launch</value></Data></ExtendedData><Point><coordinates>${launch.lng.toFixed(8)},${launch.lat.toFixed(8)},0</coordinates></Point></Placemark>`);
    const kml = `<?xml version="1.0" encoding="UTF-8"?>\n<kml xmlns="http://www.opengis.net/kml/2.2"><Document><name>${xmlEscape(name)}</name>${marks.join("")}</Document></kml>\n`;
    this.h.saveBlob(new Blob([kml], { type: "application/vnd.google-earth.kml+xml" }), `${name}.kml`);
  }
}
