// The map: Leaflet (vendored, /static/vendor/leaflet) with the mission drawn in layers.
//
// Geographic missions use Web Mercator with optional base maps (offline MBTiles from the
// server, an online tile URL); missions without a geographic frame use Leaflet's flat CRS
// with one unit = one metre east/north of launch. The mission is drawn from local metres
// (geo.js projects them to lon/lat; UAV positions use the server's lat/lon when it sends them).

import { forward as mgrsForward } from "./vendor/mgrs/mgrs.esm.js";

const L = window.L;

// Leaflet 1.9's canvas renderer can be asked to draw after its map was removed (an
// animation frame or a zoom end still pending when the page re-creates the map): it then
// throws "Cannot read properties of undefined (reading 'save')". Drawing on a renderer
// that has no canvas any more is meaningless, so those calls are skipped (the vendored
// file stays unmodified).
for (const name of ["_redraw", "_update", "_updatePaths", "_draw", "_clear", "_updateStyle"]) {
  const orig = L.Canvas.prototype[name];
  if (typeof orig !== "function") continue;
  L.Canvas.prototype[name] = function guarded(...args) {
    if (!this._ctx) return undefined;
    return orig.apply(this, args);
  };
}

export const STATUS_LABEL = {
  idle: "on ground",
  flying: "flying",
  holding: "holding",
  loiter: "loitering",
  rtl: "returning",
  home: "landed",
  lost: "lost",
  depleted: "battery empty",
};
const AIRBORNE = new Set(["flying", "holding", "rtl", "loiter"]);

/** MGRS grid reference (1 m) of a lat/lon, or "" outside MGRS (the poles). */
export function mgrsOf(lat, lon) {
  try {
    const s = mgrsForward([lon, lat], 5);
    // 32TMT1234567890 -> 32T MT 12345 67890, the way it is read out on the radio
    const m = /^(\d{1,2}[A-Z])([A-Z]{2})(\d{5})(\d{5})$/.exec(s);
    return m ? `${m[1]} ${m[2]} ${m[3]} ${m[4]}` : s;
  } catch {
    return "";
  }
}

export function fmtLatLon(lat, lon) {
  return `${Math.abs(lat).toFixed(5)}°${lat >= 0 ? "N" : "S"} ${Math.abs(lon).toFixed(5)}°${lon >= 0 ? "E" : "W"}`;
}

function divIcon(cls, html) {
  return L.divIcon({ className: cls, html, iconSize: [0, 0] });
}

export class MapView {
  /** @param {HTMLElement} el the map container */
  constructor(el) {
    this.el = el;
    this.map = null;
    this.geo = null; // true: Web Mercator, false: flat metres
    this.scene = null;
    this.userMoved = false;
    this.basemaps = { offline: null, online: null, custom: "" };
    this.onTileError = null;
    this.onClick = null; // (latlng, {x, y} | null) => void
    this.clickMode = null; // "target", "launch" or null
    this.extra = []; // layers kept across map re-creation (the plan drawing)
    this.onRecreate = null;
    this._wpKey = null;
    this._create(true);
  }

  /** Geographic (Web Mercator) or flat-metres map; re-creates the Leaflet map if needed. */
  ensureGeo(geo) {
    if (this.geo !== geo) this._create(geo);
  }

  _create(geo) {
    const view = this.map && this.geo === geo ? [this.map.getCenter(), this.map.getZoom()] : null;
    if (this.map) {
      this.map.stop(); // a running pan/zoom animation of a removed map throws (_leaflet_pos)
      this.map.off();
      this.map.remove();
    }
    this.geo = geo;
    const opts = geo
      ? { preferCanvas: true, zoomSnap: 0.25, maxZoom: 22, worldCopyJump: true }
      : { preferCanvas: true, crs: L.CRS.Simple, zoomSnap: 0.25, minZoom: -6, maxZoom: 6 };
    const map = L.map(this.el, { ...opts, attributionControl: true, keyboard: true });
    this.map = map;
    map.attributionControl.setPrefix("Leaflet");
    if (view) map.setView(view[0], view[1]);
    else if (geo) map.setView([47.3725, 8.5435], 14);
    else map.setView([0, 0], -1);
    this.groups = {
      area: L.layerGroup().addTo(map),
      waypoints: L.layerGroup().addTo(map),
      routes: L.layerGroup().addTo(map),
      trails: L.layerGroup().addTo(map),
      uavs: L.layerGroup().addTo(map),
      sightings: L.layerGroup().addTo(map),
    };
    this.base = {};
    this._wpKey = null;
    this.wp = [];
    this.uavLayers = new Map();
    this.sightLayers = new Map();
    this.launch = null;
    this._controls();
    map.on("mousemove", (e) => this._showCursor(e.latlng));
    map.on("mouseout", () => { this.cursor.textContent = "move the pointer over the map for its coordinates"; });
    map.on("zoomend", () => this._radii());
    map.on("dragstart", () => { this.userMoved = true; });
    map.on("zoomstart", (e) => { if (e && e.originalEvent) this.userMoved = true; });
    map.on("click", (e) => {
      if (this.clickMode && this.onClick) this.onClick(e.latlng, this.toXY(e.latlng), this.clickMode);
    });
    if (!this._resize) {
      // the page layout changes the map's size (alerts, banners): tell Leaflet, refit if untouched
      this._resize = new ResizeObserver(() => {
        this.map.invalidateSize({ pan: false });
        if (this.scene && !this.userMoved) this.fit();
      });
      this._resize.observe(this.el);
    }
    this.extra.forEach((layer) => layer.addTo(map));
    this._applyBasemaps();
    if (this.onRecreate) this.onRecreate(map);
    if (this.scene) this._render(true);
  }

  _controls() {
    const map = this.map;
    L.control.scale({ metric: true, imperial: false, maxWidth: 160 }).addTo(map);
    const Cursor = L.Control.extend({
      onAdd: () => {
        const d = L.DomUtil.create("div", "leaflet-control map-cursor");
        d.id = "map-cursor";
        d.setAttribute("aria-live", "off");
        d.textContent = "move the pointer over the map for its coordinates";
        return d;
      },
    });
    this.cursor = new Cursor({ position: "bottomleft" }).addTo(map).getContainer();
    const North = L.Control.extend({
      onAdd: () => {
        const d = L.DomUtil.create("div", "leaflet-control map-north");
        d.setAttribute("aria-label", "north is up");
        d.innerHTML = '<svg viewBox="-10 -14 20 30" width="20" height="30" aria-hidden="true"><path d="M0,-13 L8,9 L0,4 L-8,9 Z"/></svg><b>N</b>';
        return d;
      },
    });
    new North({ position: "topright" }).addTo(map);
    const Wind = L.Control.extend({
      onAdd: () => {
        const d = L.DomUtil.create("div", "leaflet-control map-wind");
        d.id = "map-wind";
        d.setAttribute("role", "img");
        d.innerHTML = '<svg viewBox="-12 -12 24 24" width="26" height="26" aria-hidden="true"><path d="M0,-11 L7,3 L1.6,0.5 L1.6,11 L-1.6,11 L-1.6,0.5 L-7,3 Z"/></svg><span class="wind-val"></span>';
        this.windEl = d;
        this._showWind();
        return d;
      },
    });
    new Wind({ position: "topright" }).addTo(map);
    this.layerControl = L.control.layers({}, {
      "Search area and no-fly zones": this.groups.area,
      "Waypoints": this.groups.waypoints,
      "Planned routes": this.groups.routes,
      "Trails": this.groups.trails,
      "UAVs and launch": this.groups.uavs,
      "Sightings": this.groups.sightings,
    }, { position: "topright", collapsed: true }).addTo(map);
  }

  /** The wind planned with: {speed (m/s), from (degrees true it blows from)} or null. The
   * arrow points where it blows to; the label says speed and where it comes from. */
  setWind(w) {
    this.wind = w;
    this._showWind();
  }

  _showWind() {
    const d = this.windEl;
    if (!d) return;
    const w = this.wind;
    d.hidden = !w;
    if (!w) return;
    const calm = !(w.speed > 0);
    d.dataset.calm = calm ? "yes" : "no";
    d.dataset.speed = String(w.speed);
    d.dataset.from = String(w.from);
    d.querySelector("svg").style.transform = `rotate(${(w.from + 180) % 360}deg)`;
    const from = String(Math.round(w.from) % 360).padStart(3, "0");
    d.querySelector(".wind-val").textContent = calm ? "calm" : `${w.speed.toFixed(1)} m/s ${from}°`;
    d.setAttribute("aria-label", calm ? "wind: calm" : `wind ${w.speed.toFixed(1)} m/s from ${from} degrees`);
  }

  /** Base maps: {offline: {url, minzoom, maxzoom, bounds, attribution} | null, online: url | null, custom: url}. */
  setBasemaps(b) {
    this.basemaps = { ...this.basemaps, ...b };
    this._applyBasemaps();
  }

  _applyBasemaps() {
    const map = this.map;
    Object.values(this.base).forEach((layer) => {
      this.layerControl.removeLayer(layer);
      map.removeLayer(layer);
    });
    this.base = {};
    if (!this.geo) return;
    const plain = L.layerGroup();
    this.base["No base map"] = plain;
    const { offline, online, custom } = this.basemaps;
    const report = (url) => {
      let told = false;
      return () => {
        if (!told && this.onTileError) this.onTileError(url);
        told = true;
      };
    };
    if (offline) {
      const o = { minNativeZoom: offline.minzoom, maxNativeZoom: offline.maxzoom, maxZoom: 22, attribution: offline.attribution || offline.name };
      if (offline.bounds) {
        const [w, s, e, n] = offline.bounds;
        o.bounds = L.latLngBounds([s, w], [n, e]);
      }
      this.base[`Offline: ${offline.name}`] = L.tileLayer(offline.url, o);
    }
    const url = custom || online;
    if (url) {
      const t = L.tileLayer(url, { maxZoom: 22, maxNativeZoom: 19, attribution: url.includes("openstreetmap") ? "© OpenStreetMap contributors" : "" });
      t.on("tileerror", report(url));
      this.base["Online tiles"] = t;
    }
    Object.entries(this.base).forEach(([name, layer]) => this.layerControl.addBaseLayer(layer, name));
    const first = offline ? this.base[`Offline: ${offline.name}`] : url ? this.base["Online tiles"] : plain;
    first.addTo(map);
    this.el.dataset.base = offline ? "offline" : url ? "online" : "none";
  }

  // -- coordinates --------------------------------------------------------------------------
  /** Local metres -> Leaflet LatLng. */
  toLatLng(x, y) {
    const p = this.scene && this.scene.proj;
    if (this.geo && p) {
      const [lon, lat] = p.toLonLat(x, y);
      return L.latLng(lat, lon);
    }
    return L.latLng(y, x);
  }

  /** Leaflet LatLng -> local metres {x, y} (null on a geographic map without a mission frame). */
  toXY(ll) {
    if (!this.geo) return { x: ll.lng, y: ll.lat };
    const p = this.scene && this.scene.proj;
    if (!p) return null;
    const [x, y] = p.toXY(ll.lng, ll.lat);
    return { x, y };
  }

  _showCursor(ll) {
    if (!this.geo) {
      const e = Math.round(ll.lng);
      const n = Math.round(ll.lat);
      this.cursor.textContent = `${Math.abs(e)} m ${e >= 0 ? "E" : "W"}, ${Math.abs(n)} m ${n >= 0 ? "N" : "S"} of launch (this mission has no geographic frame)`;
      return;
    }
    const lon = ((((ll.lng + 180) % 360) + 360) % 360) - 180;
    const parts = [fmtLatLon(ll.lat, lon)];
    const g = mgrsOf(ll.lat, lon);
    if (g) parts.push(`MGRS ${g}`);
    const xy = this.toXY(ll);
    if (xy) {
      const e = Math.round(xy.x);
      const n = Math.round(xy.y);
      parts.push(`${Math.abs(e)} m ${e >= 0 ? "E" : "W"}, ${Math.abs(n)} m ${n >= 0 ? "N" : "S"} of launch`);
    }
    this.cursor.textContent = parts.join(" · ");
  }

  /** Pixels per metre at the current zoom (for waypoint sizes). */
  _pxPerMetre() {
    const z = this.map.getZoom();
    if (!this.geo) return 2 ** z;
    const lat = this.map.getCenter().lat;
    return 2 ** z / (156543.03 * Math.cos((lat * Math.PI) / 180));
  }

  // -- the scene ----------------------------------------------------------------------------
  setScene(scene) {
    const fresh = !this.scene || !scene || this.scene.coords !== scene.coords;
    this.scene = scene;
    this._render(fresh);
    if (fresh && scene && !this.userMoved) this.fit();
  }

  fit() {
    const s = this.scene;
    if (!s) return;
    const pts = s.coords.map(([x, y]) => this.toLatLng(x, y));
    (s.uavs || []).forEach((u) => pts.push(this._uavLatLng(u)));
    let b = L.latLngBounds(pts);
    this.groups.area.eachLayer((l) => { if (l.getBounds) b = b.extend(l.getBounds()); });
    if (b.isValid()) this.map.fitBounds(b, { paddingTopLeft: [30, 60], paddingBottomRight: [30, 50], maxZoom: this.geo ? 19 : 4, animate: false });
    this.userMoved = false;
  }

  _uavLatLng(u) {
    if (this.geo && u.lat !== undefined && u.lon !== undefined) return L.latLng(u.lat, u.lon);
    return this.toLatLng(u.x, u.y);
  }

  _render(fresh) {
    const s = this.scene;
    if (!s) {
      Object.values(this.groups).forEach((g) => g.clearLayers());
      this.wp = [];
      this.uavLayers.clear();
      this.sightLayers.clear();
      this._wpKey = null;
      return;
    }
    if (fresh || this._wpKey !== s.coords) this._rebuild(s);
    this._waypoints(s);
    this._uavs(s);
    this._sightings(s);
  }

  _rebuild(s) {
    Object.values(this.groups).forEach((g) => g.clearLayers());
    this.uavLayers.clear();
    this.sightLayers.clear();
    this._wpKey = s.coords;
    if (this.geo && s.areaGeo) {
      L.geoJSON(s.areaGeo, { style: { color: "#1d4ed8", weight: 2, fillColor: "#2563eb", fillOpacity: 0.08 }, interactive: false, pmIgnore: true }).addTo(this.groups.area);
    }
    if (this.geo && s.exclusionsGeo) {
      L.geoJSON(s.exclusionsGeo, { style: { color: "#b91c1c", weight: 2, dashArray: "6 4", fillColor: "#dc2626", fillOpacity: 0.18 }, interactive: false, pmIgnore: true }).addTo(this.groups.area);
    }
    this.wp = s.coords.map(([x, y], i) => {
      if (i === s.source) return null;
      const m = L.circleMarker(this.toLatLng(x, y), { radius: 4, weight: 1.5, color: "#6b7280", fillColor: "#fff", fillOpacity: 1, interactive: false, pmIgnore: true });
      m._state = "";
      m.addTo(this.groups.waypoints);
      return m;
    });
    const [hx, hy] = s.coords[s.source];
    this.launch = L.marker(this.toLatLng(hx, hy), { icon: divIcon("launch-icon", '<span class="launch-mk" title="launch">H</span>'), keyboard: false, interactive: false, pmIgnore: true });
    this.launch.addTo(this.groups.uavs);
    this._radii();
  }

  _radii() {
    const s = this.scene;
    if (!s || !this.wp.length) return;
    const r = Math.max(2.5, Math.min(7, 0.18 * s.spacing * this._pxPerMetre()));
    this.wp.forEach((m) => m && m.setRadius(r));
  }

  _waypoints(s) {
    this.wp.forEach((m, i) => {
      if (!m) return;
      let state;
      if (s.visited.has(i)) state = "v";
      else if (s.assigned.has(i)) state = `a${s.assigned.get(i)}`;
      else state = "u";
      if (m._state === state) return;
      m._state = state;
      if (state === "v") m.setStyle({ color: "#4b5563", fillColor: "#6b7280", weight: 1.5 });
      else if (state === "u") m.setStyle({ color: "#9ca3af", fillColor: "#fff", weight: 1.5 });
      else m.setStyle({ color: s.colours[s.assigned.get(i) % s.colours.length], fillColor: "#fff", weight: 2.5 });
    });
  }

  _uavs(s) {
    const seen = new Set();
    (s.uavs || []).forEach((u) => {
      seen.add(u.uav);
      const colour = s.colours[u.uav % s.colours.length];
      let e = this.uavLayers.get(u.uav);
      if (!e) {
        const label = String(u.uav + 1); // people count UAVs from 1
        const html = `<div class="uav-mk" data-uav="${label}" style="--c:${colour}"><svg class="arrow" viewBox="-12 -16 24 32" width="24" height="32" aria-hidden="true"><path d="M0,-14 L9,10 L0,5 L-9,10 Z"/></svg><svg class="cross" viewBox="-10 -10 20 20" width="20" height="20" aria-hidden="true"><path d="M-8,-8 L8,8 M8,-8 L-8,8"/></svg><span class="uav-lab">${label}</span></div>`;
        e = {
          marker: L.marker(this._uavLatLng(u), { icon: divIcon("uav-icon", html), keyboard: false, title: `UAV ${label}`, pmIgnore: true }).addTo(this.groups.uavs),
          route: L.polyline([], { color: colour, weight: 3, opacity: 0.85, interactive: false, pmIgnore: true }).addTo(this.groups.routes),
          trail: L.polyline([], { color: colour, weight: 5, opacity: 0.35, interactive: false, pmIgnore: true }).addTo(this.groups.trails),
        };
        this.uavLayers.set(u.uav, e);
      }
      const here = this._uavLatLng(u);
      e.marker.setLatLng(here);
      const el = e.marker.getElement();
      if (el) {
        const mk = el.querySelector(".uav-mk");
        mk.dataset.status = u.status;
        mk.classList.toggle("stale", !!u.stale);
        const hd = s.headings.get(u.uav);
        // heading: angle from east, counter-clockwise (map frame); CSS rotates clockwise from north
        const deg = hd === undefined ? 0 : 90 - (hd * 180) / Math.PI;
        mk.querySelector(".arrow").style.transform = `rotate(${deg}deg)`;
      }
      const airborne = AIRBORNE.has(u.status);
      const route = airborne ? (u.status === "rtl" ? [s.source] : s.routes.get(u.uav) || []) : [];
      e.route.setLatLngs(route.length ? this._flown(here, route, s.vias && s.vias.get(u.uav), s.coords) : []);
      e.route.setStyle({ dashArray: u.status === "rtl" ? "8 6" : null, color: u.stale ? "#9ca3af" : colour });
      const trail = s.trails.get(u.uav) || [];
      e.trail.setLatLngs(trail.map(([x, y]) => this.toLatLng(x, y)));
    });
    // not flying yet: the planned routes from launch
    if (s.plannedRoutes) {
      s.plannedRoutes.forEach((r, k) => {
        let e = this.uavLayers.get(`plan${k}`);
        const colour = s.colours[k % s.colours.length];
        if (!e) {
          e = { route: L.polyline([], { color: colour, weight: 2.5, opacity: 0.8, interactive: false, pmIgnore: true }).addTo(this.groups.routes) };
          this.uavLayers.set(`plan${k}`, e);
        }
        const start = this.toLatLng(...s.coords[s.starts ? s.starts[k] : s.source]);
        e.route.setLatLngs(this._flown(start, r, s.vias && s.vias.get(k), s.coords));
        seen.add(`plan${k}`);
      });
    }
    [...this.uavLayers.keys()].forEach((k) => {
      if (seen.has(k)) return;
      const e = this.uavLayers.get(k);
      Object.values(e).forEach((layer) => layer.remove());
      this.uavLayers.delete(k);
    });
  }

  /** The polyline flown from `start` through the nodes `route`: before each node, the
   * via-points of the leg that ends there (`vias[i]`, lon/lat, routed round the no-fly zones
   * by the server; plain points, not waypoints), then the node. */
  _flown(start, route, vias, coords) {
    const pts = [start];
    route.forEach((n, i) => {
      const via = this.geo && vias ? vias[i] : null;
      if (via) via.forEach(([lon, lat]) => pts.push(L.latLng(lat, lon)));
      pts.push(this.toLatLng(...coords[n]));
    });
    return pts;
  }

  _sightings(s) {
    (s.sightings || []).forEach((t, i) => {
      if (this.sightLayers.has(t.id)) return;
      const ll = this.geo && t.lat !== null && t.lat !== undefined ? L.latLng(t.lat, t.lon) : this.toLatLng(t.x, t.y);
      const html = `<div class="target-mk" data-id="${t.id}"><span class="ring"></span><span class="target-lab">TARGET ${i + 1}</span></div>`;
      const m = L.marker(ll, { icon: divIcon("target-icon", html), title: `Sighting ${i + 1}`, zIndexOffset: 1000, pmIgnore: true });
      const where = t.lat !== null && t.lat !== undefined ? `${fmtLatLon(t.lat, t.lon)}<br>MGRS ${mgrsOf(t.lat, t.lon)}` : `${t.x.toFixed(0)} m E, ${t.y.toFixed(0)} m N`;
      const pop = document.createElement("div");
      pop.innerHTML = `<b>Sighting ${i + 1}</b><br>${where}<br>`;
      pop.append(document.createTextNode(`${t.uav ? `UAV ${t.uav}` : "operator"}${t.note ? `: ${t.note}` : ""}`));
      m.bindPopup(pop);
      m.addTo(this.groups.sightings);
      this.sightLayers.set(t.id, m);
    });
  }

  /** Centre on a sighting (or any lat/lon or local point). */
  panTo(ll) {
    this.map.panTo(ll);
  }
}
