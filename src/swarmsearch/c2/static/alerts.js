// Alerts with severity: critical ones stay until someone acknowledges them (recorded by the
// server: who and when), warnings while their condition holds; an optional beep (WebAudio).

const SEVERITY_ORDER = { critical: 0, warning: 1, info: 2 };

export function utc(ms) {
  return new Date(ms).toISOString().slice(11, 19);
}

export function ago(ms) {
  const s = Math.max(0, Math.round(ms / 1000));
  if (s < 60) return `${s} s`;
  if (s < 3600) return `${Math.floor(s / 60)} min ${String(s % 60).padStart(2, "0")} s`;
  return `${Math.floor(s / 3600)} h ${String(Math.floor((s % 3600) / 60)).padStart(2, "0")} min`;
}

export class Alerts {
  /**
   * @param {HTMLElement} box the always-visible list of open alerts
   * @param {(alert) => Promise<boolean>} onAck records an acknowledgement; resolves true if saved
   */
  constructor(box, onAck) {
    this.box = box;
    this.onAck = onAck;
    this.items = new Map(); // key -> alert
    this.sound = false;
    this.audio = null;
    this.canAck = true;
    setInterval(() => this._nag(), 15000);
  }

  reset() {
    this.items.clear();
    this.render();
  }

  /** Raise (or keep) an alert; returns true if it is new. */
  raise({ key, severity, title, detail = "", at = Date.now() }) {
    const old = this.items.get(key);
    if (old) {
      old.active = true;
      if (detail) old.detail = detail;
      return false;
    }
    this.items.set(key, { key, severity, title, detail, since: at, active: true, acked: null });
    if (severity === "critical") this.beep();
    this.render();
    return true;
  }

  /** The condition is gone: warnings go, critical alerts stay until acknowledged. */
  clear(key) {
    const a = this.items.get(key);
    if (!a || !a.active) return;
    a.active = false;
    if (a.severity !== "critical") this.items.delete(key);
    this.render();
  }

  has(key) {
    return this.items.has(key);
  }

  acknowledged(key, ack) {
    const a = this.items.get(key);
    if (a) a.acked = ack;
    else this.items.set(key, { key, severity: "critical", title: ack.title || key, detail: "", since: ack.at * 1000, active: false, acked: ack });
    this.render();
  }

  open() {
    return [...this.items.values()]
      .filter((a) => !a.acked && (a.severity === "critical" || a.active))
      .sort((a, b) => SEVERITY_ORDER[a.severity] - SEVERITY_ORDER[b.severity] || b.since - a.since);
  }

  setCanAck(ok) {
    if (this.canAck === ok) return;
    this.canAck = ok;
    this.render();
  }

  render() {
    const open = this.open();
    const box = this.box;
    box.dataset.count = String(open.length);
    box.dataset.critical = String(open.filter((a) => a.severity === "critical").length);
    box.textContent = "";
    const head = document.createElement("span");
    head.className = "alerts-head";
    head.textContent = open.length ? `Open alerts (${open.length})` : "No open alerts";
    box.append(head);
    open.forEach((a) => {
      const div = document.createElement("div");
      div.className = "alert";
      div.dataset.sev = a.severity;
      div.dataset.key = a.key;
      const sev = document.createElement("span");
      sev.className = "sev";
      sev.textContent = a.severity.toUpperCase();
      const title = document.createElement("span");
      title.className = "title";
      title.textContent = a.title + (a.detail ? `: ${a.detail}` : "") + (a.active ? "" : " (condition cleared)");
      const age = document.createElement("span");
      age.className = "age";
      age.dataset.since = String(a.since);
      age.textContent = `since ${utc(a.since)} UTC`;
      div.append(sev, title, age);
      if (a.severity === "critical") {
        const b = document.createElement("button");
        b.type = "button";
        b.className = "btn small ack";
        b.textContent = "Acknowledge";
        b.disabled = !this.canAck;
        b.setAttribute("aria-label", `Acknowledge: ${a.title}`);
        b.addEventListener("click", async () => {
          b.disabled = true;
          const ok = await this.onAck(a);
          if (!ok) b.disabled = false;
        });
        div.append(b);
      }
      box.append(div);
    });
    this.tick();
  }

  /** Refresh the ages (once a second). */
  tick() {
    const now = Date.now();
    this.box.querySelectorAll(".age").forEach((el) => {
      const since = Number(el.dataset.since);
      el.textContent = `since ${utc(since)} UTC (${ago(now - since)} ago)`;
    });
  }

  setSound(on) {
    this.sound = on;
    if (on) {
      const Ctx = window.AudioContext || window.webkitAudioContext;
      if (Ctx && !this.audio) this.audio = new Ctx();
      if (this.audio && this.audio.state === "suspended") this.audio.resume();
      this.beep();
    }
  }

  /** Three short tones at 880 Hz. */
  beep() {
    if (!this.sound || !this.audio) return;
    const ctx = this.audio;
    const t0 = ctx.currentTime + 0.02;
    for (let i = 0; i < 3; i++) {
      const osc = ctx.createOscillator();
      const gain = ctx.createGain();
      osc.frequency.value = 880;
      gain.gain.setValueAtTime(0.0001, t0 + i * 0.25);
      gain.gain.exponentialRampToValueAtTime(0.3, t0 + i * 0.25 + 0.02);
      gain.gain.exponentialRampToValueAtTime(0.0001, t0 + i * 0.25 + 0.18);
      osc.connect(gain).connect(ctx.destination);
      osc.start(t0 + i * 0.25);
      osc.stop(t0 + i * 0.25 + 0.2);
    }
    this.beeps = (this.beeps || 0) + 1;
  }

  _nag() {
    if (this.open().some((a) => a.severity === "critical")) this.beep();
  }
}
