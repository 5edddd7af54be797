// What every canvas view of the page shares: it redraws at most once per animation
// frame, whenever asked or resized, at the screen's pixel density.

export class CanvasView {
  /** @param {HTMLCanvasElement} canvas  @param {{w: number, h: number}} fallback CSS size */
  constructor(canvas, fallback) {
    this.canvas = canvas;
    this.ctx = canvas.getContext("2d");
    this._fallback = fallback;
    this._pending = false;
    new ResizeObserver(() => this.draw()).observe(canvas);
  }

  _size() {
    const c = this.canvas;
    return { w: c.clientWidth || this._fallback.w, h: c.clientHeight || this._fallback.h };
  }

  draw() {
    if (this._pending) return;
    this._pending = true;
    requestAnimationFrame(() => {
      this._pending = false;
      this._draw();
    });
  }

  /** Size the backing store to the CSS size x devicePixelRatio; return a cleared context in CSS px. */
  _begin() {
    const c = this.canvas;
    const dpr = window.devicePixelRatio || 1;
    const { w, h } = this._size();
    if (c.width !== Math.round(w * dpr) || c.height !== Math.round(h * dpr)) {
      c.width = Math.round(w * dpr);
      c.height = Math.round(h * dpr);
    }
    const ctx = this.ctx;
    ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
    ctx.clearRect(0, 0, w, h);
    return { ctx, w, h };
  }
}
