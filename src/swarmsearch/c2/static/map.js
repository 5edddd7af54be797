// The map: a canvas in local metres (x east, y north), optionally over web map tiles.

import { CanvasView } from "./canvas.js";
import { lonlatToTile, tileToLonLat } from "./geo.js";

const STATUS_LABEL = {
  idle: "on ground",
  flying: "flying",
  holding: "holding",
  rtl: "returning",
  home: "landed",
  lost: "lost",
  depleted: "battery empty",
};
export { STATUS_LABEL };

export class MapView extends CanvasView {
  constructor(canvas) {
    super(canvas, { w: 600, h: 400 });
    this.scene = null;
    this.view = null; // {cx, cy, scale (px per m)}
    this.userMoved = false;
    this.tileUrl = "";
    this.tiles = new Map(); // key -> {img, ok}
    this.tileErrors = 0;
    this.onTileError = null;
    this._bind();
  }

  setScene(scene) {
    this.scene = scene;
    if (!this.userMoved || !this.view) this.fit(false);
    this.draw();
  }

  setTileUrl(url) {
    this.tileUrl = url || "";
    this.tiles.clear();
    this.tileErrors = 0;
    this.draw();
  }

  /** Bounding box of what the mission covers: nodes, area, UAVs. */
  bounds() {
    const s = this.scene;
    if (!s) return null;
    let x0 = Infinity, y0 = Infinity, x1 = -Infinity, y1 = -Infinity;
    const add = (x, y) => {
      x0 = Math.min(x0, x); y0 = Math.min(y0, y); x1 = Math.max(x1, x); y1 = Math.max(y1, y);
    };
    s.coords.forEach(([x, y]) => add(x, y));
    (s.area || []).forEach((poly) => poly.forEach((ring) => ring.forEach(([x, y]) => add(x, y))));
    (s.uavs || []).forEach((u) => add(u.x, u.y));
    if (!isFinite(x0)) return null;
    return { x0, y0, x1, y1 };
  }

  fit(redraw = true) {
    const b = this.bounds();
    if (!b) return;
    const { w, h } = this._size();
    const pad = 36;
    const sx = (w - 2 * pad) / Math.max(b.x1 - b.x0, 1);
    const sy = (h - 2 * pad) / Math.max(b.y1 - b.y0, 1);
    this.view = { cx: (b.x0 + b.x1) / 2, cy: (b.y0 + b.y1) / 2, scale: Math.max(1e-4, Math.min(sx, sy)) };
    this.userMoved = false;
    if (redraw) this.draw();
  }

  zoom(factor, px, py) {
    if (!this.view) return;
    const { w, h } = this._size();
    px = px ?? w / 2;
    py = py ?? h / 2;
    const [mx, my] = this.toWorld(px, py);
    this.view.scale *= factor;
    // keep the point under the cursor in place
    this.view.cx = mx - (px - w / 2) / this.view.scale;
    this.view.cy = my + (py - h / 2) / this.view.scale;
    this.userMoved = true;
    this.draw();
  }

  pan(dxPx, dyPx) {
    if (!this.view) return;
    this.view.cx -= dxPx / this.view.scale;
    this.view.cy += dyPx / this.view.scale;
    this.userMoved = true;
    this.draw();
  }

  toScreen(x, y) {
    const { w, h } = this._size();
    const v = this.view;
    return [w / 2 + (x - v.cx) * v.scale, h / 2 - (y - v.cy) * v.scale];
  }

  toWorld(px, py) {
    const { w, h } = this._size();
    const v = this.view;
    return [v.cx + (px - w / 2) / v.scale, v.cy - (py - h / 2) / v.scale];
  }

  _bind() {
    const c = this.canvas;
    let drag = null;
    c.addEventListener("wheel", (ev) => {
      ev.preventDefault();
      const r = c.getBoundingClientRect();
      this.zoom(ev.deltaY < 0 ? 1.2 : 1 / 1.2, ev.clientX - r.left, ev.clientY - r.top);
    }, { passive: false });
    c.addEventListener("pointerdown", (ev) => {
      drag = { x: ev.clientX, y: ev.clientY };
      c.setPointerCapture(ev.pointerId);
    });
    c.addEventListener("pointermove", (ev) => {
      if (!drag) return;
      this.pan(ev.clientX - drag.x, ev.clientY - drag.y);
      drag = { x: ev.clientX, y: ev.clientY };
    });
    const end = () => { drag = null; };
    c.addEventListener("pointerup", end);
    c.addEventListener("pointercancel", end);
    c.addEventListener("dblclick", () => this.fit());
    c.addEventListener("keydown", (ev) => {
      const step = 60;
      const keys = {
        "+": () => this.zoom(1.25), "=": () => this.zoom(1.25), "-": () => this.zoom(0.8),
        "0": () => this.fit(), ArrowLeft: () => this.pan(step, 0), ArrowRight: () => this.pan(-step, 0),
        ArrowUp: () => this.pan(0, step), ArrowDown: () => this.pan(0, -step),
      };
      if (keys[ev.key]) { ev.preventDefault(); keys[ev.key](); }
    });
  }

  _draw() {
    const { ctx, w, h } = this._begin();
    const s = this.scene;
    if (!s) {
      ctx.fillStyle = "#6b7280";
      ctx.font = "16px system-ui, sans-serif";
      ctx.fillText("No mission selected: create one with \"New mission\".", 20, 30);
      return;
    }
    if (!this.view) this.fit(false);
    if (!this.view) return;
    if (this.tileUrl && s.proj) this._drawTiles(ctx, s.proj, w, h);
    this._drawArea(ctx, s);
    this._drawWaypoints(ctx, s);
    this._drawRoutes(ctx, s);
    this._drawTrails(ctx, s);
    this._drawLaunch(ctx, s);
    this._drawUavs(ctx, s);
    this._drawScale(ctx, w, h);
  }

  _path(ctx, ring) {
    ring.forEach(([x, y], i) => {
      const [px, py] = this.toScreen(x, y);
      if (i === 0) ctx.moveTo(px, py);
      else ctx.lineTo(px, py);
    });
    ctx.closePath();
  }

  _drawArea(ctx, s) {
    if (s.area && s.area.length) {
      ctx.beginPath();
      s.area.forEach((poly) => poly.forEach((ring) => this._path(ctx, ring)));
      ctx.fillStyle = "rgba(37, 99, 235, 0.10)";
      ctx.fill("evenodd");
      ctx.strokeStyle = "#2563eb";
      ctx.lineWidth = 2;
      ctx.stroke();
    }
    if (s.exclusions && s.exclusions.length) {
      ctx.beginPath();
      s.exclusions.forEach((poly) => poly.forEach((ring) => this._path(ctx, ring)));
      ctx.fillStyle = "rgba(185, 28, 28, 0.15)";
      ctx.fill("evenodd");
      ctx.strokeStyle = "#b91c1c";
      ctx.setLineDash([6, 4]);
      ctx.lineWidth = 1.5;
      ctx.stroke();
      ctx.setLineDash([]);
    }
  }

  _drawWaypoints(ctx, s) {
    const r = Math.max(2.5, Math.min(7, 0.18 * s.spacing * this.view.scale));
    s.coords.forEach(([x, y], i) => {
      if (i === s.source) return;
      const [px, py] = this.toScreen(x, y);
      ctx.beginPath();
      ctx.arc(px, py, r, 0, 2 * Math.PI);
      if (s.visited.has(i)) {
        ctx.fillStyle = "#6b7280";
        ctx.fill();
      } else if (s.assigned.has(i)) {
        ctx.fillStyle = "#fff";
        ctx.fill();
        ctx.strokeStyle = s.colours[s.assigned.get(i) % s.colours.length];
        ctx.lineWidth = 2.5;
        ctx.stroke();
      } else {
        ctx.fillStyle = "#fff";
        ctx.fill();
        ctx.strokeStyle = "#9ca3af";
        ctx.lineWidth = 1.5;
        ctx.stroke();
      }
    });
  }

  _drawRoutes(ctx, s) {
    ctx.lineJoin = "round";
    (s.uavs || []).forEach((u) => {
      const colour = s.colours[u.uav % s.colours.length];
      const route = s.routes.get(u.uav) || [];
      const airborne = ["flying", "holding", "rtl"].includes(u.status);
      if (!airborne) return;
      ctx.beginPath();
      let [px, py] = this.toScreen(u.x, u.y);
      ctx.moveTo(px, py);
      const nodes = u.status === "rtl" ? [s.source] : route;
      nodes.forEach((n) => {
        const [x, y] = s.coords[n];
        [px, py] = this.toScreen(x, y);
        ctx.lineTo(px, py);
      });
      ctx.strokeStyle = colour;
      ctx.lineWidth = 2.5;
      ctx.setLineDash(u.status === "rtl" ? [8, 6] : []);
      ctx.globalAlpha = 0.85;
      ctx.stroke();
      ctx.globalAlpha = 1;
      ctx.setLineDash([]);
    });
  }

  _drawTrails(ctx, s) {
    s.trails.forEach((trail, k) => {
      if (trail.length < 2) return;
      ctx.beginPath();
      trail.forEach(([x, y], i) => {
        const [px, py] = this.toScreen(x, y);
        if (i === 0) ctx.moveTo(px, py);
        else ctx.lineTo(px, py);
      });
      ctx.strokeStyle = s.colours[k % s.colours.length];
      ctx.globalAlpha = 0.35;
      ctx.lineWidth = 5;
      ctx.stroke();
      ctx.globalAlpha = 1;
    });
  }

  _drawLaunch(ctx, s) {
    const [x, y] = s.coords[s.source];
    const [px, py] = this.toScreen(x, y);
    ctx.fillStyle = "#111827";
    ctx.fillRect(px - 9, py - 9, 18, 18);
    ctx.fillStyle = "#fff";
    ctx.font = "bold 13px system-ui, sans-serif";
    ctx.textAlign = "center";
    ctx.textBaseline = "middle";
    ctx.fillText("H", px, py + 1);
    ctx.textAlign = "start";
    ctx.textBaseline = "alphabetic";
  }

  _drawUavs(ctx, s) {
    (s.uavs || []).forEach((u) => {
      const colour = s.colours[u.uav % s.colours.length];
      const [px, py] = this.toScreen(u.x, u.y);
      const hd = s.headings.get(u.uav);
      ctx.save();
      ctx.translate(px, py);
      if (u.status === "lost" || u.status === "depleted") {
        ctx.strokeStyle = "#b91c1c";
        ctx.lineWidth = 4;
        ctx.beginPath();
        ctx.moveTo(-9, -9); ctx.lineTo(9, 9); ctx.moveTo(9, -9); ctx.lineTo(-9, 9);
        ctx.stroke();
      } else {
        // heading: angle in the map frame (x east, y north); screen y is flipped
        ctx.rotate(hd === undefined ? 0 : -hd + Math.PI / 2);
        ctx.beginPath();
        ctx.moveTo(0, -14);
        ctx.lineTo(9, 10);
        ctx.lineTo(0, 5);
        ctx.lineTo(-9, 10);
        ctx.closePath();
        ctx.fillStyle = colour;
        ctx.fill();
        ctx.strokeStyle = "#111";
        ctx.lineWidth = 1.5;
        ctx.stroke();
      }
      ctx.restore();
      const label = `${u.uav}`;
      ctx.font = "bold 14px system-ui, sans-serif";
      const tw = ctx.measureText(label).width;
      ctx.fillStyle = "rgba(255,255,255,0.9)";
      ctx.fillRect(px + 11, py - 22, tw + 8, 18);
      ctx.strokeStyle = colour;
      ctx.lineWidth = 2;
      ctx.strokeRect(px + 11, py - 22, tw + 8, 18);
      ctx.fillStyle = "#111";
      ctx.fillText(label, px + 15, py - 8);
    });
  }

  _drawScale(ctx, w, h) {
    const target = 120 / this.view.scale; // metres for ~120 px
    const p = 10 ** Math.floor(Math.log10(target));
    const m = [1, 2, 5, 10].map((f) => f * p).filter((v) => v <= target).pop() || p;
    const len = m * this.view.scale;
    const x = 16, y = h - 18;
    ctx.fillStyle = "rgba(255,255,255,0.85)";
    ctx.fillRect(x - 6, y - 22, len + 70, 32);
    ctx.strokeStyle = "#111";
    ctx.lineWidth = 3;
    ctx.beginPath();
    ctx.moveTo(x, y - 6); ctx.lineTo(x, y); ctx.lineTo(x + len, y); ctx.lineTo(x + len, y - 6);
    ctx.stroke();
    ctx.fillStyle = "#111";
    ctx.font = "13px system-ui, sans-serif";
    ctx.fillText(m >= 1000 ? `${m / 1000} km` : `${m} m`, x + len + 8, y);
    // north arrow
    const nx = w - 28, ny = h - 64;
    ctx.beginPath();
    ctx.moveTo(nx, ny - 16); ctx.lineTo(nx + 8, ny + 8); ctx.lineTo(nx, ny + 3); ctx.lineTo(nx - 8, ny + 8);
    ctx.closePath();
    ctx.fill();
    ctx.font = "bold 13px system-ui, sans-serif";
    ctx.textAlign = "center";
    ctx.fillText("N", nx, ny + 24);
    ctx.textAlign = "start";
  }

  _drawTiles(ctx, proj, w, h) {
    // zoom level whose tile pixels are about as big as the canvas pixels
    const mpp = 1 / this.view.scale;
    const z = Math.max(0, Math.min(19, Math.round(Math.log2((156543.03 * Math.cos(proj.lat0 * Math.PI / 180)) / mpp))));
    const corners = [[0, 0], [w, 0], [0, h], [w, h]].map(([px, py]) => {
      const [x, y] = this.toWorld(px, py);
      const [lon, lat] = proj.toLonLat(x, y);
      return lonlatToTile(lon, lat, z);
    });
    const tx0 = Math.floor(Math.min(...corners.map((c) => c[0])));
    const tx1 = Math.floor(Math.max(...corners.map((c) => c[0])));
    const ty0 = Math.floor(Math.min(...corners.map((c) => c[1])));
    const ty1 = Math.floor(Math.max(...corners.map((c) => c[1])));
    if ((tx1 - tx0 + 1) * (ty1 - ty0 + 1) > 64) return;
    const n = 2 ** z;
    for (let tx = tx0; tx <= tx1; tx++) {
      for (let ty = ty0; ty <= ty1; ty++) {
        if (ty < 0 || ty >= n) continue;
        const img = this._tile(z, ((tx % n) + n) % n, ty);
        if (!img) continue;
        const [lonA, latA] = tileToLonLat(tx, ty, z);
        const [lonB, latB] = tileToLonLat(tx + 1, ty + 1, z);
        const [ax, ay] = this.toScreen(...proj.toXY(lonA, latA));
        const [bx, by] = this.toScreen(...proj.toXY(lonB, latB));
        ctx.drawImage(img, ax, ay, bx - ax + 0.5, by - ay + 0.5);
      }
    }
    ctx.fillStyle = "rgba(255,255,255,0.35)"; // keep the overlay readable
    ctx.fillRect(0, 0, w, h);
  }

  _tile(z, x, y) {
    const key = `${z}/${x}/${y}`;
    const t = this.tiles.get(key);
    if (t) return t.ok ? t.img : null;
    if (this.tiles.size > 400) this.tiles.clear();
    const img = new Image();
    const entry = { img, ok: false };
    this.tiles.set(key, entry);
    img.onload = () => { entry.ok = true; this.draw(); };
    img.onerror = () => {
      this.tileErrors += 1;
      if (this.tileErrors === 1 && this.onTileError) this.onTileError(this.tileUrl);
    };
    img.src = this.tileUrl.replace("{z}", z).replace("{x}", x).replace("{y}", y).replace("{s}", "a");
    return null;
  }
}
