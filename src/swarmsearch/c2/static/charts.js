// Small line charts on a canvas: y in percent (0..100) over mission time.

import { CanvasView } from "./canvas.js";

function niceStep(range, target) {
  const raw = range / target;
  const p = 10 ** Math.floor(Math.log10(raw));
  return [1, 2, 5, 10].map((f) => f * p).find((v) => v >= raw) || p * 10;
}

function fmtTime(s) {
  if (s >= 3600) return `${Math.floor(s / 3600)}h${String(Math.floor((s % 3600) / 60)).padStart(2, "0")}`;
  return `${Math.floor(s / 60)}:${String(Math.floor(s % 60)).padStart(2, "0")}`;
}

export class LineChart extends CanvasView {
  /** @param {HTMLCanvasElement} canvas  @param {{yLabel?: string, refLines?: number[]}} opts */
  constructor(canvas, opts = {}) {
    super(canvas, { w: 300, h: 150 });
    this.opts = opts;
    this.series = [];
  }

  /** series: [{label, colour, points: [[t, percent], ...], dash?}] */
  setSeries(series) {
    this.series = series;
    this.draw();
  }

  _draw() {
    const { ctx, w, h } = this._begin();
    const L = 40, R = 10, T = 22, B = 24;
    const pw = w - L - R, ph = h - T - B;
    let tmax = 60;
    this.series.forEach((s) => s.points.forEach(([t]) => { if (t > tmax) tmax = t; }));
    const X = (t) => L + (t / tmax) * pw;
    const Y = (v) => T + ph - (Math.max(0, Math.min(100, v)) / 100) * ph;
    // grid and axes
    ctx.font = "11px system-ui, sans-serif";
    ctx.fillStyle = "#4b5563";
    ctx.strokeStyle = "#e5e7eb";
    ctx.lineWidth = 1;
    for (let v = 0; v <= 100; v += 25) {
      ctx.beginPath(); ctx.moveTo(L, Y(v)); ctx.lineTo(L + pw, Y(v)); ctx.stroke();
      ctx.textAlign = "right"; ctx.fillText(`${v}%`, L - 4, Y(v) + 4);
    }
    const step = niceStep(tmax, 5);
    ctx.textAlign = "center";
    for (let t = 0; t <= tmax + 1e-9; t += step) {
      ctx.beginPath(); ctx.moveTo(X(t), T); ctx.lineTo(X(t), T + ph); ctx.stroke();
      ctx.fillText(fmtTime(t), X(t), h - 8);
    }
    ctx.textAlign = "start";
    (this.opts.refLines || []).forEach((v) => {
      ctx.strokeStyle = "#b91c1c"; ctx.setLineDash([4, 4]);
      ctx.beginPath(); ctx.moveTo(L, Y(v)); ctx.lineTo(L + pw, Y(v)); ctx.stroke();
      ctx.setLineDash([]);
    });
    ctx.strokeStyle = "#374151";
    ctx.beginPath(); ctx.moveTo(L, T); ctx.lineTo(L, T + ph); ctx.lineTo(L + pw, T + ph); ctx.stroke();
    // lines
    ctx.lineJoin = "round";
    this.series.forEach((s) => {
      if (!s.points.length) return;
      ctx.beginPath();
      s.points.forEach(([t, v], i) => (i ? ctx.lineTo(X(t), Y(v)) : ctx.moveTo(X(t), Y(v))));
      ctx.strokeStyle = s.colour;
      ctx.lineWidth = 2.2;
      ctx.setLineDash(s.dash || []);
      ctx.stroke();
      ctx.setLineDash([]);
    });
    // legend (top right)
    let lx = L + pw - 4;
    ctx.font = "bold 11px system-ui, sans-serif";
    ctx.textAlign = "right";
    [...this.series].reverse().forEach((s) => {
      if (!s.label) return;
      const tw = ctx.measureText(s.label).width;
      ctx.fillStyle = s.colour;
      ctx.fillRect(lx - tw - 14, 5, 10, 10);
      ctx.fillStyle = "#111";
      ctx.fillText(s.label, lx, 14);
      lx -= tw + 22;
    });
    ctx.textAlign = "start";
  }
}
