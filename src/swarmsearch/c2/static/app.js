// The swarmsearch C2 page: map, fleet panel, alerts, sightings, charts and controls of one
// mission, and planning a new one on the map.
//
// Data: REST once per mission (instance, plans, visits, telemetry, the whole event history,
// sightings, alert acknowledgements), then the WebSocket stream (state at 10 Hz and events).
// Plans and visits are fetched again when a state message says they changed. When the
// stream is down or silent the page says so (banner, grey markers, commands disabled) and
// on reconnect it resyncs: the snapshot, the events after the last one it has, the plans,
// visits and sightings.
//
// UAVs are 0-based indexes inside the page (as in the state messages of this API, see
// api.js) and shown to people from 1.

import {
  allEvents, api, ApiError, download, fromApiUav, getToken, normaliseState, saveBlob, setToken,
  setUnauthorizedHandler, streamHello, streamUrl, toApiUav,
} from "./api.js";
import { ago, Alerts, utc } from "./alerts.js";
import { LineChart } from "./charts.js";
import { makeFrame } from "./geo.js";
import { fmtLatLon, MapView, mgrsOf, STATUS_LABEL } from "./map.js";
import { PlanTool } from "./plan.js";

// matplotlib tab10, the colours of the exported KML/GeoJSON tours
const COLOURS = ["#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f", "#bcbd22", "#17becf"];
const AIRBORNE = new Set(["flying", "holding", "rtl", "loiter"]);
const TRAIL_POINTS = 400;
const $ = (id) => document.getElementById(id);
const name1 = (k) => `UAV ${k + 1}`;

// -- settings (kept in the browser) -----------------------------------------------------------
const SETTINGS_KEY = "swarmsearch-c2-settings";
const DEFAULTS = {
  staleAfter: 3, // s without a state message on an active mission: the link is down
  uavGreyAfter: 5, // s without news from an airborne UAV: its marker and row go grey
  batteryWarn: 30, // % below which an airborne UAV raises a warning
  marginS: 60, // s over the time home below which the flight left is critical
  sound: false,
  operator: "",
};
const CFG = { ...DEFAULTS, ...JSON.parse(localStorage.getItem(SETTINGS_KEY) || "{}") };
function saveSettings() {
  localStorage.setItem(SETTINGS_KEY, JSON.stringify(CFG));
}

const S = {
  mid: null,
  missions: [],
  inst: null,
  proj: null,
  spacing: 50,
  plans: new Map(), // version -> {reason, clock, routes}
  planVersion: 0,
  visits: new Map(), // node -> {uav, clock}
  state: null,
  trails: new Map(),
  headings: new Map(),
  battery: new Map(), // uav -> [[t, %]]
  seen: new Map(), // uav -> {key, at}: when its telemetry last changed (ms, this browser)
  sightings: [],
  ws: null,
  wsOpen: false,
  wsTimer: null,
  wsGen: 0,
  lastMsgAt: 0,
  lastStateAt: 0,
  stale: false,
  outage: null, // {since, key}
  outages: 0,
  fetchingVisits: false,
  fetchingPlans: false,
  lastEventId: 0,
  eventTimer: null,
  conditions: new Map(), // condition -> key of its open alert
};

const map = new MapView($("map"));
const covChart = new LineChart($("chart-coverage"));
const batChart = new LineChart($("chart-battery"));
const alerts = new Alerts($("alerts"), acknowledge);
let plan = null;

// -- messages ---------------------------------------------------------------------------------
function showMessage(text, kind = "error") {
  const box = $("messages");
  for (const el of box.children) {
    if (el.dataset.text === text) box.removeChild(el);
  }
  const div = document.createElement("div");
  div.className = `msg ${kind}`;
  div.dataset.text = text;
  const span = document.createElement("span");
  span.textContent = text;
  const close = document.createElement("button");
  close.type = "button";
  close.className = "btn small";
  close.textContent = "Dismiss";
  close.addEventListener("click", () => div.remove());
  div.append(span, close);
  box.prepend(div);
  while (box.children.length > 3) box.lastChild.remove();
  if (kind === "info") setTimeout(() => div.remove(), 6000);
}

function errorText(err) {
  if (err instanceof ApiError) return err.status ? `${err.detail} (HTTP ${err.status})` : err.detail;
  return String(err && err.message ? err.message : err);
}

/** Run an async action; show the API's detail on failure. */
async function guarded(fn, what) {
  try {
    return await fn();
  } catch (err) {
    showMessage(`${what}: ${errorText(err)}`);
    return undefined;
  }
}

// -- dialogs ----------------------------------------------------------------------------------
function confirmAction(text, yesLabel = "Yes") {
  const dlg = $("confirm-dialog");
  $("confirm-text").textContent = text;
  $("confirm-yes").textContent = yesLabel;
  dlg.returnValue = "";
  return new Promise((resolve) => {
    dlg.addEventListener("close", () => resolve(dlg.returnValue === "ok"), { once: true });
    dlg.showModal();
    $("confirm-no").focus();
  });
}

let tokenWaiters = null;
function askToken(message) {
  const dlg = $("token-dialog");
  $("token-error").textContent = message || "";
  if (tokenWaiters) return tokenWaiters;
  tokenWaiters = new Promise((resolve) => {
    const form = $("token-form");
    const done = (ev) => {
      ev.preventDefault();
      const value = $("token-input").value.trim();
      if (!value) return;
      setToken(value);
      form.removeEventListener("submit", done);
      dlg.close();
      tokenWaiters = null;
      resolve(value);
    };
    form.addEventListener("submit", done);
    dlg.addEventListener("cancel", (ev) => ev.preventDefault()); // no way around it
    $("token-input").value = "";
    dlg.showModal();
    $("token-input").focus();
  });
  return tokenWaiters;
}

setUnauthorizedHandler(async (err) => {
  const had = getToken();
  setToken("");
  await askToken(had ? `The token was refused: ${err.detail}` : "");
});

// -- formatting -------------------------------------------------------------------------------
function fmtClock(s) {
  if (s === null || s === undefined || !isFinite(s)) return "-";
  s = Math.max(0, s);
  const h = Math.floor(s / 3600);
  const m = Math.floor((s % 3600) / 60);
  const sec = Math.floor(s % 60);
  const mm = String(m).padStart(2, "0");
  const ss = String(sec).padStart(2, "0");
  return h ? `${h}:${mm}:${ss}` : `${mm}:${ss}`;
}

function fmtDist(x, y) {
  const e = Math.round(x);
  const n = Math.round(y);
  return `${Math.abs(e)} m ${e >= 0 ? "E" : "W"}, ${Math.abs(n)} m ${n >= 0 ? "N" : "S"}`;
}

function fmtAge(ms) {
  return ms < 10000 ? `${(ms / 1000).toFixed(1)} s` : ago(ms);
}


// -- mission list -----------------------------------------------------------------------------
async function loadMissions(select) {
  const list = await api("/api/missions");
  S.missions = list;
  const sel = $("mission-select");
  sel.textContent = "";
  if (!list.length) {
    const o = document.createElement("option");
    o.value = "";
    o.textContent = "no missions yet";
    sel.append(o);
  }
  list.forEach((m) => {
    const o = document.createElement("option");
    o.value = m.mission;
    o.textContent = `${m.name} (${m.state})`;
    sel.append(o);
  });
  const wanted = select || new URLSearchParams(location.hash.slice(1)).get("m") || S.mid;
  const chosen = list.find((m) => m.mission === wanted) || list[list.length - 1];
  if (chosen) {
    sel.value = chosen.mission;
    if (chosen.mission !== S.mid) await openMission(chosen.mission);
  } else {
    await openMission(null);
  }
}

/** Every 10 s: new missions and their states in the selector (without switching). */
async function refreshMissionList() {
  const sel = $("mission-select");
  if (document.activeElement === sel || document.hidden) return;
  let list;
  try {
    list = await api("/api/missions", { retry: false });
  } catch {
    return; // the stream's reconnect loop reports a server that is gone
  }
  const known = [...sel.options].map((o) => o.value).filter(Boolean);
  if (list.length !== known.length || list.some((m, i) => m.mission !== known[i])) {
    sel.textContent = "";
    list.forEach((m) => {
      const o = document.createElement("option");
      o.value = m.mission;
      sel.append(o);
    });
    if (S.mid) sel.value = S.mid;
  }
  list.forEach((m) => updateMissionOption(m));
  if (!S.mid && list.length) {
    const mid = list[list.length - 1].mission;
    sel.value = mid;
    await guarded(() => openMission(mid), "Open mission");
  }
}

async function openMission(mid) {
  closeStream();
  Object.assign(S, {
    mid, inst: null, proj: null, state: null, sightings: [],
    plans: new Map(), planVersion: 0, visits: new Map(), lastEventId: 0,
    trails: new Map(), headings: new Map(), battery: new Map(), seen: new Map(),
    conditions: new Map(),
  });
  $("events").textContent = "";
  alerts.reset();
  if (!mid) {
    map.setScene(null);
    renderAll();
    return;
  }
  history.replaceState(null, "", `#m=${mid}`);
  const [inst, plans, visits, tel, events, state, sightings, acks] = await Promise.all([
    api(`/api/missions/${mid}/instance`),
    api(`/api/missions/${mid}/plans`),
    api(`/api/missions/${mid}/visits`),
    api(`/api/missions/${mid}/telemetry?limit=100000`),
    allEvents(mid),
    api(`/api/missions/${mid}`),
    api(`/api/missions/${mid}/sightings`),
    api(`/api/missions/${mid}/alerts/acks`),
  ]);
  if (S.mid !== mid) return; // the operator switched meanwhile
  setInstance(inst);
  plans.forEach(addPlan);
  visits.forEach((v) => S.visits.set(v.node, { uav: fromApiUav(v.uav), clock: v.clock }));
  tel.forEach((r) => {
    const k = fromApiUav(r.uav);
    if (!S.battery.has(k)) S.battery.set(k, []);
    S.battery.get(k).push([r.clock, r.battery * 100]);
    if (!S.trails.has(k)) S.trails.set(k, []);
    S.trails.get(k).push([r.x, r.y]);
  });
  S.trails.forEach((t, k) => S.trails.set(k, t.slice(-TRAIL_POINTS)));
  S.sightings = sightings;
  events.forEach((e) => addEvent(e, false));
  acks.forEach(applyAck);
  renderSightings();
  map.userMoved = false;
  onState(normaliseState(state));
  openStream(mid);
}

function setInstance(inst) {
  S.inst = inst;
  const n = inst.nodes.length;
  S.inst.starts = inst.starts || inst.budgets.map(() => inst.source);
  S.proj = inst.frame ? makeFrame(inst.frame) : null;
  if (!plan || !plan.active) map.ensureGeo(!!S.proj);
  if (inst.frame && inst.frame.spacing) S.spacing = inst.frame.spacing;
  else {
    const xs = inst.nodes.map((p) => p[0]);
    const ys = inst.nodes.map((p) => p[1]);
    const w = Math.max(...xs) - Math.min(...xs);
    const h = Math.max(...ys) - Math.min(...ys);
    S.spacing = Math.max(1, Math.sqrt((w * h) / Math.max(n, 1)) || Math.max(w, h) / Math.max(n, 1));
  }
  $("export-form").dataset.geo = inst.frame ? "yes" : "no";
}

function addPlan(p) {
  const routes = new Map(Object.entries(p.routes || {}).map(([k, r]) => [fromApiUav(Number(k)), r]));
  S.plans.set(p.version, { version: p.version, reason: p.reason, clock: p.clock, routes, home: p.home || [] });
  S.planVersion = Math.max(S.planVersion, p.version);
}

// -- events and the alerts they raise -----------------------------------------------------------
const CRITICAL_EVENTS = {
  lost: (e) => `${name1(e.uav)} lost`,
  depleted: (e) => `${name1(e.uav)} battery empty away from launch`,
  zone_crossing: () => "Route crosses a no-fly zone",
  planner_fallback: () => "Planning step failed",
  step_failed: () => "Mission step failed",
  safe_action: () => "Safety action taken",
  sighting: () => "TARGET FOUND",
  refused: (e) => `${name1(e.uav)}: command refused by the autopilot`,
  start_refused: (e) => `${name1(e.uav)}: start refused by the autopilot`,
  no_telemetry: (e) => `${name1(e.uav)} sends no telemetry`,
};
const WARNING_EVENTS = {
  battery_drop: (e) => `${name1(e.uav)} battery dropped`,
  battery_low: (e) => `${name1(e.uav)} battery below the model`,
  return_early: (e) => `${name1(e.uav)} returning on its own`,
  wind: () => "Wind changed",
  wind_strong: () => "Wind close to the slowest UAV's airspeed",
  stale: (e) => `${name1(e.uav)}: no fresh telemetry (not replanned)`,
  autopilot: (e) => `${name1(e.uav)}: autopilot message`,
};

function eventKey(e) {
  const u = e.uav === null || e.uav === undefined ? "-" : e.uav + 1;
  return `${e.kind}:${u}:${Number(e.clock).toFixed(1)}`;
}

/** Add an event to the log (REST events have an id; streamed ones are replaced on sync). */
function addEvent(e, live) {
  const ol = $("events");
  if (e.id) {
    if (e.id <= S.lastEventId) return;
    S.lastEventId = e.id;
    const pending = [...ol.querySelectorAll("li[data-pending]")].find((li) => li.dataset.key === eventKey(e));
    if (pending) pending.remove();
  }
  const li = document.createElement("li");
  li.dataset.key = eventKey(e);
  li.dataset.kind = e.kind;
  if (!e.id) li.dataset.pending = "yes";
  const k = document.createElement("span");
  k.className = "ek";
  const when = e.created_at ? ` ${utc(e.created_at * 1000)}Z` : "";
  k.textContent = `${fmtClock(e.clock)}${when} ${e.kind}`;
  li.append(k, document.createTextNode(` ${e.message}`));
  ol.prepend(li);
  const at = e.created_at ? e.created_at * 1000 : Date.now();
  // the server's own level when it sends one (critical / warning / info), else by kind
  const level = e.level || (CRITICAL_EVENTS[e.kind] ? "critical" : WARNING_EVENTS[e.kind] ? "warning" : "info");
  const title = (CRITICAL_EVENTS[e.kind] || WARNING_EVENTS[e.kind] || (() => e.kind.replace(/_/g, " ")))(e);
  if (level === "critical") {
    alerts.raise({ key: eventKey(e), severity: "critical", title, detail: e.message, at });
  } else if (live && level === "warning") {
    const key = eventKey(e);
    alerts.raise({ key, severity: "warning", title, detail: e.message, at });
    setTimeout(() => alerts.clear(key), 120000);
  }
  $("events-count").textContent = String(ol.children.length);
}

/** The events after the last one this page has (and the acknowledgements if one came). */
async function syncEvents() {
  const mid = S.mid;
  if (!mid) return;
  const got = await allEvents(mid, S.lastEventId);
  if (mid !== S.mid) return;
  got.forEach((e) => addEvent(e, true));
  if (got.some((e) => e.kind === "alert_ack")) (await api(`/api/missions/${mid}/alerts/acks`)).forEach(applyAck);
  if (got.some((e) => e.kind === "sighting")) await refreshSightings();
}

function applyAck(a) {
  alerts.acknowledged(a.key, a);
}

async function acknowledge(alert) {
  const who = $("operator").value.trim();
  if (!who) {
    showMessage("Acknowledge: type your name in the Operator field first (it is recorded with the acknowledgement)");
    $("operator").focus();
    return false;
  }
  const ack = await guarded(
    () => api(`/api/missions/${S.mid}/alerts/ack`, { method: "POST", body: { key: alert.key, who, title: alert.title } }),
    "Acknowledge",
  );
  if (!ack) return false;
  applyAck(ack);
  return true;
}

// -- stream -----------------------------------------------------------------------------------
// How late messages arrive: local time minus the server's `ts`, less the smallest such
// difference seen (which absorbs any clock offset between the two machines).
function noteDelay(ts) {
  const offset = Date.now() / 1000 - ts;
  S.skew = S.skew === null || S.skew === undefined ? offset : Math.min(S.skew, offset);
  S.delay = offset - S.skew;
  S.lastMessageAt = Date.now();
}

setInterval(() => {
  if (!S.ws || $("conn").dataset.state === "offline" || $("conn").dataset.state === "connecting") return;
  const silent = (Date.now() - (S.lastMessageAt || Date.now())) / 1000;
  if (silent > 20) setConn("stale", `stale: nothing for ${silent.toFixed(0)} s`);
  else if ((S.delay || 0) > 2) setConn("stale", `behind by ${S.delay.toFixed(1)} s`);
  else setConn("live");
}, 1000);

function refreshHistory() {
  if (S.mid && S.state) refreshPlans(S.state.plan_version).catch(() => {});
}

function setConn(state, text) {
  const el = $("conn");
  el.dataset.state = state;
  el.textContent = text || state;
}

function closeStream() {
  S.wsGen += 1;
  clearTimeout(S.wsTimer);
  if (S.ws) {
    S.ws.onclose = null;
    S.ws.onmessage = null;
    S.ws.onerror = null;
    try { S.ws.close(); } catch { /* already closed */ }
  }
  S.ws = null;
  S.wsOpen = false;
  setConn("offline");
}

function openStream(mid, delay = 0) {
  const gen = S.wsGen;
  setConn("connecting", "connecting...");
  if (S.seqMid !== mid) {
    S.seqMid = mid;
    S.lastSeq = null;
    S.skew = null;
  }
  const ws = new WebSocket(streamUrl(mid, S.lastSeq ?? undefined));
  S.ws = ws;
  let got = false;
  ws.onopen = () => streamHello(ws);
  ws.onmessage = (ev) => {
    if (gen !== S.wsGen) return;
    S.lastMsgAt = Date.now();
    let msg;
    try { msg = JSON.parse(ev.data); } catch { return; }
    if (typeof msg.seq === "number") {
      // a message already seen (sent again after a lag notice) is skipped
      if (!msg.snapshot && msg.type !== "ping" && S.lastSeq !== null && msg.seq <= S.lastSeq) return;
      S.lastSeq = Math.max(S.lastSeq ?? 0, msg.seq);
    }
    if (typeof msg.ts === "number") noteDelay(msg.ts);
    if (!got) {
      got = true;
      S.wsOpen = true;
      setConn("live");
      if (S.outage) resync(mid); // back after an outage: catch up on what was missed
    }
    if (msg.type === "lag") {
      showMessage(`The live stream fell behind${msg.missed ? ` (${msg.missed} messages skipped)` : ""}; the state was reloaded.`, "info");
      refreshHistory();
    }
    if (msg.type === "state") {
      S.lastStateAt = Date.now();
      onState(normaliseState(msg));
    } else if (msg.type === "event") {
      msg.uav = fromApiUav(msg.uav);
      addEvent(msg, true);
      clearTimeout(S.eventTimer);
      S.eventTimer = setTimeout(() => guarded(syncEvents, "Events"), 400);
    }
    freshness();
  };
  ws.onerror = () => {}; // the close handler explains
  ws.onclose = async () => {
    if (gen !== S.wsGen) return;
    S.wsOpen = false;
    setConn("offline", "reconnecting...");
    freshness();
    if (!got && !S.outage) {
      // refused before a message: find out why over REST (401 asks for the token)
      const ok = await guarded(() => api(`/api/missions/${mid}`), "Live stream");
      if (ok === undefined && gen === S.wsGen) setConn("offline", "stream refused");
    }
    if (gen !== S.wsGen) return;
    const wait = got ? 500 : Math.min(5000, Math.max(1000, delay * 2));
    S.wsTimer = setTimeout(() => {
      if (gen === S.wsGen) openStream(mid, wait);
    }, wait);
  };
}

/** After a reconnect: snapshot, events since the last one, plans, visits, sightings. */
async function resync(mid) {
  await guarded(async () => {
    const st = await api(`/api/missions/${mid}`);
    if (mid !== S.mid) return;
    onState(normaliseState(st));
    await syncEvents();
    await refreshPlans(st.plan_version);
    await refreshVisits();
    await refreshSightings();
    document.body.dataset.resyncs = String(Number(document.body.dataset.resyncs || 0) + 1);
  }, "Resync");
}

function missionActive() {
  const st = S.state;
  if (!st) return false;
  if (st.state === "running" || st.state === "paused") return true;
  return st.state === "aborted" && st.uavs.some((u) => AIRBORNE.has(u.status));
}

/** Is what the page shows live? Banner, disabled commands and grey markers when not. */
function freshness() {
  if (!S.mid) return;
  const now = Date.now();
  const quiet = missionActive() ? now - S.lastStateAt > CFG.staleAfter * 1000 : now - S.lastMsgAt > 20000 + CFG.staleAfter * 1000;
  const stale = !S.wsOpen || quiet;
  if (stale && !S.outage) {
    S.outages += 1;
    const since = S.lastMsgAt || now;
    S.outage = { since, key: `link:${S.mid}:${S.outages}` };
    alerts.raise({ key: S.outage.key, severity: "critical", title: "Link to the C2 server down", detail: "no live data; commands disabled", at: now });
  } else if (!stale && S.outage) {
    alerts.clear(S.outage.key);
    S.outage = null;
  }
  if (stale !== S.stale) {
    S.stale = stale;
    document.body.dataset.stale = stale ? "yes" : "no";
    $("stale-banner").hidden = !stale;
    alerts.setCanAck(!stale);
    renderAll();
  }
  if (stale) {
    const since = S.outage.since;
    $("stale-text").textContent = `NO LIVE DATA since ${utc(since)} UTC (${ago(now - since)}): positions and states shown are old. Commands are disabled. Reconnecting...`;
  }
}

// -- state ------------------------------------------------------------------------------------
function onState(st) {
  if (!S.inst || st.mission !== S.mid) return;
  const prev = S.state;
  S.state = st;
  const now = Date.now();
  const alarm = $("alarm");
  alarm.hidden = !st.degraded;
  if (st.degraded) alarm.textContent = `Mission degraded: ${st.failures} failed step(s) in a row — ${st.last_error || "see the events"}`;
  if (st.uavs.length > S.inst.budgets.length) refreshInstance();
  if (st.plan_version > S.planVersion) refreshPlans(st.plan_version);
  if (st.visited > S.visits.size + 1) refreshVisits();
  st.uavs.forEach((u) => {
    // the server's age of the vehicle's last fresh report; a server without it: the
    // last time the values changed
    if (typeof u.telemetry_age === "number") S.seen.set(u.uav, { at: now - u.telemetry_age * 1000 });
    else if (u.telemetry_age === undefined) {
      const key = `${u.x},${u.y},${u.battery},${u.status}`;
      const seen = S.seen.get(u.uav);
      if (!seen || seen.key !== key) S.seen.set(u.uav, { key, at: now });
    }
    if (!S.trails.has(u.uav)) S.trails.set(u.uav, []);
    const trail = S.trails.get(u.uav);
    const last = trail[trail.length - 1];
    if (!last || Math.hypot(u.x - last[0], u.y - last[1]) > 0.5) {
      if (last) S.headings.set(u.uav, Math.atan2(u.y - last[1], u.x - last[0]));
      trail.push([u.x, u.y]);
      if (trail.length > TRAIL_POINTS) trail.shift();
    }
    if (!S.battery.has(u.uav)) S.battery.set(u.uav, []);
    const b = S.battery.get(u.uav);
    const lb = b[b.length - 1];
    if (u.status !== "lost" && (!lb || st.clock - lb[0] >= 1)) {
      b.push([st.clock, u.battery * 100]);
      if (b.length > 4000) S.battery.set(u.uav, b.filter((_, i) => i % 2 === 0));
    }
  });
  stateAlerts(st);
  if (!prev || prev.state !== st.state) updateMissionOption(st);
  renderAll();
}

/** Battery against the direct time home + margin (critical) and the warning level, per
 * airborne UAV. Each time a condition starts it is a new alert (its key carries the mission
 * time), so one acknowledged earlier does not hide a new occurrence. */
function stateAlerts(st) {
  const cond = (name, on, make) => {
    const id = `${name}:${S.mid}`;
    const key = S.conditions.get(id);
    if (on) {
      const k = key || `${id}:${Math.round(st.clock)}`;
      S.conditions.set(id, k);
      alerts.raise({ key: k, ...make() });
    } else if (key) {
      alerts.clear(key);
      S.conditions.delete(id);
    }
  };
  st.uavs.forEach((u) => {
    const k = u.uav + 1;
    const airborne = AIRBORNE.has(u.status);
    // the flight straight home: what it needs if it is recalled now
    const home = airborne ? directHome(u) : 0;
    cond(`battery-home:${k}`, airborne && u.flight_left < home + CFG.marginS, () => ({
      severity: "critical",
      title: `${name1(u.uav)} battery below its time home + margin`,
      detail: `${(u.flight_left / 60).toFixed(1)} min left, ${(home / 60).toFixed(1)} min home, margin ${CFG.marginS} s`,
    }));
    cond(`battery-low:${k}`, airborne && u.battery * 100 < CFG.batteryWarn, () => ({
      severity: "warning",
      title: `${name1(u.uav)} battery low`,
      detail: `${(u.battery * 100).toFixed(0)} %`,
    }));
  });
}

function updateMissionOption(st) {
  const opt = [...$("mission-select").options].find((o) => o.value === st.mission);
  if (opt) opt.textContent = `${st.name} (${st.state})`;
}

async function refreshInstance() {
  if (S.fetchingInstance) return;
  S.fetchingInstance = true;
  try {
    const mid = S.mid;
    const inst = await api(`/api/missions/${mid}/instance`);
    if (mid === S.mid) setInstance(inst);
  } catch (err) {
    showMessage(`Instance: ${errorText(err)}`);
  } finally {
    S.fetchingInstance = false;
  }
}

async function refreshPlans(upTo) {
  if (S.fetchingPlans) return;
  S.fetchingPlans = true;
  const mid = S.mid;
  try {
    const from = S.planVersion + 1;
    if (upTo - from > 5) {
      (await api(`/api/missions/${mid}/plans`)).forEach((p) => mid === S.mid && addPlan(p));
    } else {
      for (let v = from; v <= upTo; v++) {
        const p = await api(`/api/missions/${mid}/plans/${v}`);
        if (mid === S.mid) addPlan(p);
      }
    }
  } catch (err) {
    if (!(err instanceof ApiError && err.status === 404)) showMessage(`Plans: ${errorText(err)}`);
  } finally {
    S.fetchingPlans = false;
  }
  if (mid === S.mid) {
    renderAll();
    if (S.state && S.state.plan_version > S.planVersion) refreshPlans(S.state.plan_version);
  }
}

async function refreshVisits() {
  if (S.fetchingVisits) return;
  S.fetchingVisits = true;
  const mid = S.mid;
  try {
    const visits = await api(`/api/missions/${mid}/visits`);
    if (mid === S.mid) visits.forEach((v) => S.visits.set(v.node, { uav: fromApiUav(v.uav), clock: v.clock }));
  } catch (err) {
    showMessage(`Visits: ${errorText(err)}`);
  } finally {
    setTimeout(() => { S.fetchingVisits = false; }, 300);
  }
  if (mid === S.mid) renderAll();
}

async function refreshSightings() {
  const mid = S.mid;
  const got = await api(`/api/missions/${mid}/sightings`);
  if (mid !== S.mid) return;
  S.sightings = got;
  renderSightings();
  renderMap();
}


// -- derived figures --------------------------------------------------------------------------
function currentPlan() {
  return S.plans.get(S.planVersion) || null;
}

/** What is left of UAV u's route: the rest of the route of the plan it comes from
 * (`route_plan`), from its next waypoint on. Until that plan is loaded, only the leg flown
 * now (to `next`): the newest plan loaded may be older than the state, and its legs are not
 * the ones flown, nor the ones the state's via-points (round the no-fly zones) describe. */
function remainingRoute(u) {
  if (!AIRBORNE.has(u.status) || u.status === "rtl") return [];
  if (u.next === null || u.next === undefined) return [];
  const plan = u.route_plan ? S.plans.get(u.route_plan) : currentPlan();
  const route = (plan && plan.routes.get(u.uav)) || [];
  const tail = route.length - u.route_left;
  if (u.route_left > 0 && tail >= 0 && route[tail] === u.next) return route.slice(tail);
  return [u.next];
}

/** The state's via-points of UAV u's legs (leg i ends at route[i], leg 0 from where the UAV
 * is; a UAV returning to launch flies one leg home), if they fit the route drawn for it. */
function viasFor(u, route) {
  const v = u.vias || {};
  if (u.status === "rtl" || route.length === u.route_left) return v;
  return route.length && route[0] === u.next && v[0] ? { 0: v[0] } : {};
}

function routeTime(u, nodes) {
  const c = S.inst.nodes;
  let d = 0;
  let [x, y] = [u.x, u.y];
  const path = nodes.length ? nodes : [S.inst.source];
  path.forEach((n) => {
    d += Math.hypot(c[n][0] - x, c[n][1] - y);
    [x, y] = c[n];
  });
  if (path[path.length - 1] !== S.inst.source) {
    const [sx, sy] = c[S.inst.source];
    d += Math.hypot(sx - x, sy - y);
  }
  return d / S.inst.speed;
}

/** Seconds from where UAV u is straight home, landing included: the server's flight model
 * (its speed in the wind planned with, round the no-fly zones); the distance over the speed
 * only when the state has none (no way home found). */
function directHome(u) {
  if (u.home_time !== null && u.home_time !== undefined && isFinite(u.home_time)) return u.home_time;
  const [sx, sy] = S.inst.nodes[S.inst.source];
  return Math.hypot(u.x - sx, u.y - sy) / S.inst.speed;
}



// -- rendering --------------------------------------------------------------------------------
function renderAll() {
  renderSummary();
  renderWind();
  renderButtons();
  renderFleet();
  renderMap();
  renderCharts();
}

function renderSummary() {
  const st = S.state;
  const set = (id, text, value) => {
    const el = $(id);
    el.textContent = text;
    if (value !== undefined) el.dataset.value = value;
  };
  if (!st) {
    ["m-name", "m-state", "m-clock", "m-coverage", "m-replans", "m-reason"].forEach((id) => set(id, "-", ""));
    return;
  }
  set("m-name", `${st.name} · ${st.planner} · ${st.nodes} waypoints`);
  $("m-name").title = $("m-name").textContent;
  set("m-state", S.stale ? `${st.state}?` : st.state, st.state);
  set("m-clock", fmtClock(st.clock));
  set("m-coverage", `${(st.coverage * 100).toFixed(1)} %`, st.coverage.toFixed(4));
  const replans = Math.max(0, st.plan_version - 1);
  set("m-replans", String(replans), replans);
  const cur = currentPlan();
  const recent = [...S.plans.values()].filter((p) => p.version > 1).sort((a, b) => b.version - a.version);
  if (cur && cur.version > 1) {
    const older = recent.slice(1, 3).map((p) => `v${p.version} ${p.reason}`).join(" · ");
    set("m-reason", `v${cur.version} at ${fmtClock(cur.clock)}: ${cur.reason}${older ? `  (before: ${older})` : ""}`);
  } else {
    set("m-reason", "no replan yet");
  }
}

const WIND_SOURCE = { mission: "as the mission was created", operator: "set by the operator", estimate: "estimated from telemetry" };

/** The wind planned with (the server's speed and from-degrees), who set it and how long ago
 * in mission time; the map's arrow. */
function renderWind() {
  const st = S.state;
  const el = $("wind-text");
  if (!st || !isFinite(st.wind_speed) || !isFinite(st.wind_from)) {
    el.textContent = "-";
    el.dataset.speed = el.dataset.from = el.dataset.source = "";
    map.setWind(null);
    return;
  }
  const from = String(Math.round(st.wind_from) % 360).padStart(3, "0");
  const what = st.wind_speed > 0 ? `${st.wind_speed.toFixed(1)} m/s from ${from}°` : "calm";
  const who = WIND_SOURCE[st.wind_source] || st.wind_source;
  const when = st.wind_clock === null || st.wind_clock === undefined ? "" : ` at ${fmtClock(st.wind_clock)} (${fmtClock(st.clock - st.wind_clock)} ago)`;
  el.textContent = `${what}, ${who}${when}`;
  el.dataset.speed = String(st.wind_speed);
  el.dataset.from = String(st.wind_from);
  el.dataset.source = st.wind_source || "";
  map.setWind({ speed: st.wind_speed, from: st.wind_from });
}

/** Ages, once a second and on every message: the state, each UAV's last news, the UTC clock. */
function renderAges() {
  const now = Date.now();
  $("utc-clock").textContent = `${new Date(now).toISOString().slice(11, 19)} UTC`;
  alerts.tick();
  if (!S.state) {
    $("m-age").textContent = "-";
    return;
  }
  const age = now - (S.lastStateAt || now);
  $("m-age").textContent = S.lastStateAt ? `${fmtAge(age)} ago` : "from REST";
  $("m-age").dataset.stale = S.stale ? "yes" : "no";
  document.querySelectorAll(".sighting .btn[data-act=send]").forEach((b) => {
    const t = S.sightings.find((x) => String(x.id) === b.dataset.sighting);
    if (t) labelSend(b, t);
  });
  let greyChange = false;
  document.querySelectorAll("#fleet .uav").forEach((row) => {
    const k = Number(row.dataset.uav) - 1;
    const seen = S.seen.get(k);
    const since = seen ? now - seen.at : 0;
    row.querySelector(".seen").textContent = seen ? `last seen ${fmtAge(since)} ago` : "";
    const grey = isGrey(k, row.dataset.status, now);
    if ((row.dataset.stale === "yes") !== grey) greyChange = true;
  });
  if (greyChange) {
    renderFleet();
    renderMap();
  }
}

function isGrey(k, status, now = Date.now()) {
  if (S.stale || status === "lost") return true;
  if (!AIRBORNE.has(status)) return false;
  const seen = S.seen.get(k);
  return !!seen && now - seen.at > CFG.uavGreyAfter * 1000;
}

function renderButtons() {
  const st = S.state ? S.state.state : null;
  const down = S.stale;
  $("btn-start").disabled = down || st !== "created";
  $("btn-pause").disabled = down || st !== "running";
  $("btn-resume").disabled = down || st !== "paused";
  $("btn-replan").disabled = down || st !== "running";
  $("btn-rtl-all").disabled = down || !(st === "running" || st === "paused");
  $("btn-abort").disabled = down || !st || st === "completed" || st === "aborted";
  $("btn-fault").disabled = down || !st || st === "completed" || st === "aborted";
  $("btn-wind").disabled = down || !st || st === "completed" || st === "aborted";
  $("btn-export").disabled = !S.inst;
  $("btn-mark").disabled = down || !S.inst;
  document.querySelectorAll(".sighting .btn[data-act]").forEach((b) => { b.disabled = down || !sightingActionOk(b.dataset.act); });
}

function renderFleet() {
  const box = $("fleet");
  const st = S.state;
  if (!st || !S.inst) {
    box.textContent = "";
    return;
  }
  if (box.children.length !== st.uavs.length) {
    box.textContent = "";
    st.uavs.forEach((u) => box.append(fleetRow(u.uav)));
    const sel = $("fault-uav");
    const keep = sel.value;
    sel.textContent = "";
    st.uavs.forEach((u) => {
      const o = document.createElement("option");
      o.value = String(u.uav + 1); // as people count
      o.textContent = name1(u.uav);
      sel.append(o);
    });
    if (keep) sel.value = keep;
  }
  const done = new Map();
  S.visits.forEach((v) => done.set(v.uav, (done.get(v.uav) || 0) + 1));
  const running = st.state === "running" || st.state === "paused";
  const alt = S.inst.frame && S.inst.frame.altitude;
  st.uavs.forEach((u, i) => {
    const row = box.children[i];
    row.dataset.status = u.status;
    row.dataset.x = u.x;
    row.dataset.y = u.y;
    row.dataset.battery = u.battery;
    row.dataset.stale = isGrey(u.uav, u.status) ? "yes" : "no";
    const badge = row.querySelector(".status");
    badge.dataset.s = u.status;
    const label = u.loiter !== undefined && AIRBORNE.has(u.status) && u.status !== "rtl"
      ? (u.status === "holding" ? "over target" : "to target")
      : STATUS_LABEL[u.status] || u.status;
    row.dataset.loiter = u.loiter !== undefined ? "yes" : "no";
    badge.dataset.stale = u.stale ? "1" : "";
    // no fresh position/battery: what is shown is the last known, not planned from
    badge.textContent = label + (u.stale ? " · stale" : "");
    badge.title = u.stale ? "no fresh telemetry: last known position and battery, not replanned" : "";
    const pct = Math.max(0, Math.min(100, u.battery * 100));
    const fill = row.querySelector(".fill");
    fill.style.width = `${pct}%`;
    fill.className = `fill${pct < 20 ? " low" : pct < 40 ? " mid" : ""}`;
    row.querySelector(".bar").setAttribute("aria-valuenow", pct.toFixed(0));
    row.querySelector(".battxt").textContent = `${u.stale ? "last " : ""}${pct.toFixed(0)}% · ${(u.flight_left / 60).toFixed(1)} min`;
    const rem = remainingRoute(u).filter((n) => n !== S.inst.source).length;
    const d = done.get(u.uav) || 0;
    let home;
    if (u.status === "home" || u.status === "idle") home = "at home";
    else if (u.status === "lost") home = "no contact";
    else if (u.status === "depleted") home = "down";
    else if (u.status === "rtl" || u.status === "loiter") home = `home in ${fmtClock(directHome(u))} (direct)`;
    else home = `home in ${fmtClock(routeTime(u, remainingRoute(u)))} (direct ${fmtClock(directHome(u))})`;
    row.querySelector(".line2").textContent = `waypoints ${d}/${d + rem} · ${home}`;
    const pos = u.lat !== undefined ? `${fmtLatLon(u.lat, u.lon)}` : fmtDist(u.x, u.y);
    row.querySelector(".pos").textContent = `${pos}${alt ? ` · alt ${alt} m (planned)` : ""}`;
    row.querySelector(".btn").disabled = S.stale || !(running && (u.status === "flying" || u.status === "holding"));
  });
}

function fleetRow(k) {
  const row = document.createElement("div");
  row.className = "uav";
  row.dataset.uav = String(k + 1);
  row.style.setProperty("--c", COLOURS[k % COLOURS.length]);
  row.innerHTML = `
    <span class="id">${k + 1}</span>
    <div class="line1">
      <span class="status"></span>
      <span class="bat"><span class="bar" role="meter" aria-label="battery of ${name1(k)}" aria-valuemin="0" aria-valuemax="100"><span class="fill"></span></span><span class="battxt"></span></span>
    </div>
    <button type="button" class="btn warn small rtl-one">RTL</button>
    <div class="line2"></div>
    <div class="line3"><span class="pos"></span> · <span class="seen"></span></div>`;
  row.querySelector(".rtl-one").setAttribute("aria-label", `Return ${name1(k)} to launch`);
  row.querySelector(".rtl-one").addEventListener("click", () => rtlOne(k));
  return row;
}

function renderMap() {
  if (plan && plan.active && !S.proj) {
    map.setScene(null); // planning needs a geographic map; this mission has none
    return;
  }
  if (!S.inst) {
    map.setScene(null);
    return;
  }
  const uavs = S.state ? S.state.uavs : [];
  const routes = new Map();
  const assigned = new Map();
  const visited = new Set(S.visits.keys());
  const notFlying = !S.state || S.state.state === "created";
  const cur = currentPlan();
  const vias = new Map();
  uavs.forEach((u) => {
    const r = u.loiter !== undefined ? [u.loiter] : remainingRoute(u);
    routes.set(u.uav, r);
    vias.set(u.uav, viasFor(u, notFlying ? (cur && cur.routes.get(u.uav)) || [] : r));
    r.forEach((n) => {
      if (!visited.has(n) && n !== S.inst.source && !assigned.has(n)) assigned.set(n, u.uav);
    });
  });
  let plannedRoutes = null;
  if (notFlying) {
    // not flying yet: the whole plan is assigned
    if (cur) {
      plannedRoutes = cur.routes;
      cur.routes.forEach((r, k) => r.forEach((n) => n !== S.inst.source && assigned.set(n, k)));
    }
  }
  const now = Date.now();
  map.setScene({
    coords: S.inst.nodes,
    source: S.inst.source,
    starts: S.inst.starts,
    spacing: S.spacing,
    areaGeo: S.inst.frame ? S.inst.frame.area : null,
    exclusionsGeo: S.inst.frame ? S.inst.frame.exclusions : null,
    proj: S.proj,
    visited,
    assigned,
    routes,
    plannedRoutes,
    vias,
    uavs: notFlying ? [] : uavs.map((u) => ({ ...u, stale: isGrey(u.uav, u.status, now) })),
    trails: S.trails,
    headings: S.headings,
    colours: COLOURS,
    sightings: S.sightings,
  });
}

let lastChart = 0;
function renderCharts() {
  const now = performance.now();
  if (now - lastChart < 400) return; // 2.5 Hz is plenty
  lastChart = now;
  if (!S.inst || !S.state) {
    covChart.setSeries([]);
    batChart.setSeries([]);
    return;
  }
  const n = S.inst.nodes.length;
  const times = [...S.visits.values()].map((v) => v.clock).sort((a, b) => a - b);
  const pts = [[0, 100 / n]];
  times.forEach((t, i) => pts.push([t, ((i + 2) / n) * 100]));
  pts.push([S.state.clock, S.state.coverage * 100]);
  covChart.setSeries([{ label: "coverage", colour: "#111827", points: pts }]);
  const series = [...S.battery.entries()].sort((a, b) => a[0] - b[0]).map(([k, p]) => ({
    label: name1(k),
    colour: COLOURS[k % COLOURS.length],
    points: p,
  }));
  batChart.setSeries(series);
}

// -- sightings --------------------------------------------------------------------------------
function sightingWhere(t) {
  if (t.lat !== null && t.lat !== undefined) return `${fmtLatLon(t.lat, t.lon)} · MGRS ${mgrsOf(t.lat, t.lon)}`;
  return fmtDist(t.x, t.y);
}

/** The flying UAV closest to a point (straight line) that is not already holding over a
 * target, or null. */
function nearestUav(x, y) {
  if (!S.state) return null;
  let best = null;
  S.state.uavs.forEach((u) => {
    if (!(u.status === "flying" || u.status === "holding") || u.loiter !== undefined) return;
    const d = Math.hypot(u.x - x, u.y - y);
    if (!best || d < best.d) best = { uav: u.uav, d };
  });
  return best;
}

function sightingActionOk(act) {
  const st = S.state ? S.state.state : null;
  if (act === "recall") return st === "running" || st === "paused";
  if (act === "send") return st === "running" || st === "paused";
  return true;
}

function renderSightings() {
  const box = $("sightings");
  box.textContent = "";
  $("sightings-count").textContent = String(S.sightings.length);
  $("sightings-box").dataset.count = String(S.sightings.length);
  if (!S.sightings.length) {
    box.innerHTML = '<p class="hint">No sighting yet. Use <b>Mark target</b> on the map when someone spots the target.</p>';
    return;
  }
  [...S.sightings].reverse().forEach((t) => {
    const i = S.sightings.indexOf(t) + 1;
    const div = document.createElement("div");
    div.className = "sighting";
    div.dataset.id = String(t.id);
    const h = document.createElement("div");
    h.className = "sight-title";
    h.textContent = `TARGET ${i} · ${utc(t.created_at * 1000)} UTC · mission ${fmtClock(t.clock)}`;
    const p = document.createElement("div");
    p.className = "sight-body";
    const by = t.uav ? `UAV ${t.uav}` : t.by || "operator";
    p.textContent = `${sightingWhere(t)} · seen by ${by}${t.note ? ` · ${t.note}` : ""}${t.photo ? ` · photo ${t.photo}` : ""}`;
    const acts = document.createElement("div");
    acts.className = "row";
    const near = nearestUav(t.x, t.y);
    const send = document.createElement("button");
    send.type = "button";
    send.className = "btn go small";
    send.dataset.act = "send";
    send.dataset.sighting = String(t.id);
    labelSend(send, t);
    send.addEventListener("click", () => sendToSighting(t, send.dataset.uav === "" ? null : Number(send.dataset.uav)));
    const recall = document.createElement("button");
    recall.type = "button";
    recall.className = "btn danger small";
    recall.dataset.act = "recall";
    recall.textContent = "End search, recall all";
    recall.addEventListener("click", endSearch);
    const show = document.createElement("button");
    show.type = "button";
    show.className = "btn small";
    show.textContent = "Show on map";
    show.addEventListener("click", () => map.panTo(map.geo && t.lat !== null ? [t.lat, t.lon] : map.toLatLng(t.x, t.y)));
    acts.append(send, recall, show);
    div.append(h, p, acts);
    box.append(div);
  });
  renderButtons();
}

/** The send button names the UAV it sends: the nearest flying one, as of now. */
function labelSend(btn, t) {
  const near = nearestUav(t.x, t.y);
  btn.dataset.uav = near ? String(near.uav) : "";
  btn.textContent = near ? `Send ${name1(near.uav)} (nearest, ${near.d.toFixed(0)} m) to loiter` : "Send nearest UAV to loiter (none flying)";
}

async function sendToSighting(t, k) {
  if (k === null) {
    showMessage("Send UAV: no UAV is flying");
    return;
  }
  const near = { uav: k };
  const who = name1(near.uav);
  if (!(await confirmAction(`Send ${who} to loiter over the target? The others replan to cover its waypoints.`, `Send ${who}`))) return;
  const st = await guarded(
    () => api(`/api/missions/${S.mid}/uavs/${toApiUav(near.uav)}/loiter`, { method: "POST", body: { x: t.x, y: t.y } }),
    `Send ${who}`,
  );
  if (st) {
    if (st.type === "state") onState(normaliseState(st));
    showMessage(`${who} is on its way to the target.`, "info");
  }
}

async function endSearch() {
  if (!(await confirmAction("End the search? Every UAV returns to launch and the mission ends.", "End search, recall all"))) return;
  await command("abort", "End search");
}

function bindSightings() {
  const dlg = $("sight-dialog");
  $("btn-mark").addEventListener("click", () => {
    if (map.clickMode === "target") {
      setClickMode(null);
      return;
    }
    setClickMode("target");
  });
  map.onClick = (ll, xy, mode) => {
    if (mode === "launch" && plan) {
      plan.setLaunch(ll);
      setClickMode(null);
      return;
    }
    if (mode !== "target") return;
    setClickMode(null);
    openSighting(ll, xy);
  };
  document.addEventListener("keydown", (ev) => {
    if (ev.key === "Escape" && map.clickMode) setClickMode(null);
  });
  $("sight-cancel").addEventListener("click", () => dlg.close());
  $("sight-form").addEventListener("submit", async (ev) => {
    ev.preventDefault();
    const body = {};
    const pos = $("sight-pos").value.split(",").map((v) => Number(v.trim()));
    if (pos.length !== 2 || pos.some((v) => !isFinite(v))) {
      $("sight-error").textContent = S.proj ? "Position: latitude, longitude in degrees, e.g. 47.3725, 8.5440" : "Position: x, y in metres east and north of launch";
      return;
    }
    if (S.proj) [body.lat, body.lon] = pos;
    else [body.x, body.y] = pos;
    const u = $("sight-uav").value;
    if (u) body.uav = Number(u); // 1-based, as people say it
    body.note = $("sight-note").value.trim();
    body.photo = $("sight-photo").value.trim();
    body.by = $("operator").value.trim();
    try {
      const saved = await api(`/api/missions/${S.mid}/sightings`, { method: "POST", body });
      dlg.close();
      S.sightings.push(saved);
      renderSightings();
      renderMap();
      $("sightings-box").open = true;
      await guarded(syncEvents, "Events");
    } catch (err) {
      $("sight-error").textContent = errorText(err);
    }
  });
  ["geojson", "kml"].forEach((fmt) => {
    $(`sight-export-${fmt}`).addEventListener("click", () => guarded(() => download(`/api/missions/${S.mid}/sightings/export?format=${fmt}`, `sightings.${fmt}`), "Export sightings"));
  });
}

function setClickMode(mode) {
  map.clickMode = mode;
  $("map").dataset.click = mode || "";
  $("btn-mark").setAttribute("aria-pressed", mode === "target" ? "true" : "false");
  $("map-hint").hidden = !mode;
  $("map-hint").textContent = mode === "target" ? "Click the map where the target is (Esc: cancel)." : mode === "launch" ? "Click the map at the launch point (Esc: cancel)." : "";
}

function openSighting(ll, xy) {
  const dlg = $("sight-dialog");
  $("sight-error").textContent = "";
  $("sight-pos").value = S.proj ? `${ll.lat.toFixed(6)}, ${ll.lng.toFixed(6)}` : `${xy.x.toFixed(1)}, ${xy.y.toFixed(1)}`;
  $("sight-pos-label").firstChild.textContent = S.proj ? "Position (lat, lon) " : "Position (x m east, y m north of launch) ";
  $("sight-grid").textContent = S.proj ? `MGRS ${mgrsOf(ll.lat, ll.lng)}` : "";
  const sel = $("sight-uav");
  sel.textContent = "";
  const none = document.createElement("option");
  none.value = "";
  none.textContent = "none (seen from the ground)";
  sel.append(none);
  (S.state ? S.state.uavs : []).forEach((u) => {
    const o = document.createElement("option");
    o.value = String(u.uav + 1);
    o.textContent = name1(u.uav);
    sel.append(o);
  });
  const near = xy ? nearestUav(xy.x, xy.y) : null;
  sel.value = near ? String(near.uav + 1) : "";
  $("sight-note").value = "";
  $("sight-photo").value = "";
  dlg.showModal();
  $("sight-note").focus();
}


// -- commands ---------------------------------------------------------------------------------
async function command(action, label) {
  if (!S.mid) return;
  const st = await guarded(() => api(`/api/missions/${S.mid}/${action}`, { method: "POST" }), label);
  if (st && st.type === "state") onState(normaliseState(st));
  return st;
}

async function rtlOne(k) {
  const who = name1(k);
  if (!(await confirmAction(`Return ${who} to launch now? The others replan to cover its waypoints.`, `RTL ${who}`))) return;
  const st = await guarded(() => api(`/api/missions/${S.mid}/uavs/${toApiUav(k)}/rtl`, { method: "POST" }), `RTL ${who}`);
  if (st) {
    onState(normaliseState(st));
    showMessage(`${who} is returning to launch.`, "info");
  }
}

function bindSettings() {
  const fields = { "set-stale": "staleAfter", "set-grey": "uavGreyAfter", "set-batwarn": "batteryWarn", "set-margin": "marginS" };
  Object.entries(fields).forEach(([id, key]) => {
    const el = $(id);
    el.value = CFG[key];
    el.addEventListener("change", () => {
      const v = Number(el.value);
      const lo = Number(el.min);
      const hi = Number(el.max);
      if (el.value === "" || !isFinite(v) || v < lo || v > hi) {
        showMessage(`Settings: ${el.closest("label").textContent.trim()} must be a number from ${lo} to ${hi}`);
        el.value = CFG[key];
        return;
      }
      CFG[key] = v;
      saveSettings();
    });
  });
  $("operator").value = CFG.operator;
  $("operator").addEventListener("change", () => {
    CFG.operator = $("operator").value.trim();
    saveSettings();
  });
  $("sound").checked = false; // browsers only play sound after a click: ask again per page
  $("sound").addEventListener("change", () => {
    CFG.sound = $("sound").checked;
    saveSettings();
    alerts.setSound(CFG.sound);
  });
}

function bindControls() {
  $("btn-start").addEventListener("click", () => command("start", "Start"));
  $("btn-pause").addEventListener("click", () => command("pause", "Pause"));
  $("btn-resume").addEventListener("click", () => command("resume", "Resume"));
  $("btn-replan").addEventListener("click", async () => {
    if (await command("replan", "Replan")) showMessage("Replanned (reason: operator).", "info");
  });
  $("btn-rtl-all").addEventListener("click", async () => {
    if (await confirmAction("Return EVERY UAV to launch now?", "RTL all")) {
      if (await command("rtl", "RTL all")) showMessage("All UAVs are returning to launch.", "info");
    }
  });
  $("btn-abort").addEventListener("click", async () => {
    if (await confirmAction("Abort the mission? Every UAV returns to launch and the mission ends.", "Abort mission")) {
      await command("abort", "Abort");
    }
  });
  $("mission-select").addEventListener("change", (ev) => {
    if (ev.target.value) guarded(() => openMission(ev.target.value), "Open mission");
  });
  $("zoom-fit").addEventListener("click", () => map.fit());

  const kind = $("fault-kind");
  const syncFault = () => {
    const k = kind.value;
    $("fault-uav").closest("label").hidden = k === "join";
    $("fault-amount").closest("label").hidden = k !== "battery_drop";
    $("fault-budget").closest("label").hidden = k !== "join";
  };
  kind.addEventListener("change", syncFault);
  syncFault();
  $("fault-form").addEventListener("submit", async (ev) => {
    ev.preventDefault();
    const k = kind.value;
    const fault = { kind: k };
    const uav = Number($("fault-uav").value) - 1;
    if (k !== "join") fault.uav = toApiUav(uav);
    if (k === "battery_drop") {
      fault.amount = Number($("fault-amount").value);
      if (!(fault.amount > 0 && fault.amount <= 1)) {
        showMessage("Fault: the drop is a fraction of a full battery, more than 0 and at most 1 (e.g. 0.3)");
        return;
      }
    }
    if (k === "join") {
      fault.budget = Number($("fault-budget").value);
      if (!(fault.budget > 0)) {
        showMessage("Fault: the new UAV's budget must be a positive number of seconds");
        return;
      }
    }
    if (!S.mid) return;
    const done = await guarded(() => api(`/api/missions/${S.mid}/faults`, { method: "POST", body: fault }), "Fault");
    if (done) showMessage(`Fault injected: ${k}${k !== "join" ? ` on ${name1(uav)}` : ""}.`, "info");
  });

  $("wind-box").addEventListener("toggle", () => {
    // opened: start from the wind planned with, unless the operator is typing one
    const st = S.state;
    if (!$("wind-box").open || !st || $("wind-speed").value || $("wind-from").value) return;
    $("wind-speed").value = String(Math.round(st.wind_speed * 10) / 10);
    $("wind-from").value = String(Math.round(st.wind_from));
  });
  $("wind-form").addEventListener("submit", async (ev) => {
    ev.preventDefault();
    const err = $("wind-error");
    err.textContent = "";
    const read = (id) => ($(id).value.trim() === "" ? NaN : Number($(id).value));
    const speed = read("wind-speed");
    const fromDeg = read("wind-from");
    if (!isFinite(speed) || speed < 0) {
      err.textContent = "Wind: the speed must be a number of m/s, 0 or more";
      return;
    }
    if (!isFinite(fromDeg) || fromDeg < 0 || fromDeg > 360) {
      err.textContent = "Wind: the direction it blows from must be a number of degrees from 0 to 360";
      return;
    }
    if (!S.mid) return;
    const mid = S.mid;
    try {
      const st = await api(`/api/missions/${mid}/wind`, { method: "POST", body: { speed, from_deg: fromDeg } });
      if (mid === S.mid && st && st.type === "state") onState(normaliseState(st));
      showMessage(`Wind set: ${speed} m/s from ${fromDeg}°${S.state && S.state.state === "running" ? "; the mission replans with it" : ""}.`, "info");
    } catch (e) {
      err.textContent = `Wind refused: ${errorText(e)}`;
    }
  });

  $("export-form").addEventListener("submit", async (ev) => {
    ev.preventDefault();
    const fmt = $("export-format").value;
    await guarded(() => download(`/api/missions/${S.mid}/export?format=${encodeURIComponent(fmt)}`, `mission-${S.mid}-${fmt}.zip`), "Download");
  });

  const TILE_KEY = "swarmsearch-c2-tiles";
  const saved = localStorage.getItem(TILE_KEY) || "";
  $("tile-url").value = saved;
  map.setBasemaps({ custom: saved });
  map.onTileError = (url) => showMessage(`Map tiles could not be loaded from ${url}; the map still works without them.`);
  $("tile-form").addEventListener("submit", (ev) => {
    ev.preventDefault();
    const url = $("tile-url").value.trim();
    if (url && !/^https?:\/\/.*\{z\}.*\{x\}.*\{y\}/.test(url)) {
      showMessage("Tile URL: http(s) with {z}, {x} and {y}, e.g. https://tile.openstreetmap.org/{z}/{x}/{y}.png");
      return;
    }
    localStorage.setItem(TILE_KEY, url);
    map.setBasemaps({ custom: url });
    if (url && !S.proj) showMessage("Tiles are drawn only for missions made from a geographic area.", "info");
  });
  $("tile-off").addEventListener("click", () => {
    localStorage.removeItem(TILE_KEY);
    $("tile-url").value = "";
    map.setBasemaps({ custom: "" });
  });
}


// -- create mission ---------------------------------------------------------------------------
let planners = [];

function bindCreate() {
  const dlg = $("create-dialog");
  const form = $("create-form");
  const source = () => form.querySelector('input[name="source"]:checked').value;
  const sync = () => {
    const src = source();
    form.querySelectorAll("[data-source]").forEach((el) => { el.hidden = el.dataset.source !== src; });
    form.querySelectorAll("[data-fleet]").forEach((el) => { el.hidden = src === "instance"; });
    form.querySelectorAll("[data-speed]").forEach((el) => { el.hidden = src === "instance"; });
    const gen = $("c-generator").value;
    form.querySelectorAll("[data-gen]").forEach((el) => { el.hidden = el.dataset.gen !== gen; });
  };
  form.querySelectorAll('input[name="source"]').forEach((r) => r.addEventListener("change", sync));
  $("c-generator").addEventListener("change", sync);
  sync();
  $("new-mission-btn").addEventListener("click", () => {
    $("create-error").textContent = "";
    dlg.showModal();
  });
  $("create-cancel").addEventListener("click", () => dlg.close());
  form.addEventListener("submit", async (ev) => {
    ev.preventDefault();
    $("create-error").textContent = "";
    let body;
    try {
      body = await createBody(source());
    } catch (err) {
      $("create-error").textContent = err.message;
      return;
    }
    const submit = $("create-submit");
    submit.disabled = true;
    submit.textContent = "Planning...";
    try {
      const st = await api("/api/missions", { method: "POST", body });
      dlg.close();
      showMessage(`Mission "${st.name}" created (${st.nodes} waypoints, ${st.uavs.length} UAVs).`, "info");
      await loadMissions(st.mission);
    } catch (err) {
      const text = errorText(err);
      $("create-error").textContent = text;
      showMessage(`Create mission: ${text}`);
    } finally {
      submit.disabled = false;
      submit.textContent = "Create mission";
    }
  });
}

function num(id, label) {
  const v = Number($(id).value);
  if ($(id).value === "" || !isFinite(v)) throw new Error(`${label}: a number is needed`);
  return v;
}

async function readJsonFile(id, label) {
  const f = $(id).files[0];
  if (!f) throw new Error(`${label}: choose a file`);
  const text = await f.text();
  try {
    return JSON.parse(text);
  } catch (err) {
    throw new Error(`${label}: ${f.name} is not valid JSON (${err.message})`);
  }
}

async function createBody(src) {
  const body = { planner: $("c-planner").value, start: $("c-start").checked };
  const name = $("c-name").value.trim();
  if (name) body.name = name;
  if (src === "instance") {
    body.instance = await readJsonFile("c-instance", "Instance file");
    return body;
  }
  const k = num("c-uavs", "Fleet size");
  const bmin = num("c-bmin", "Budget min");
  const bmax = num("c-bmax", "Budget max");
  body.speed = num("c-speed", "Speed");
  if (src === "generator") {
    body.generator = $("c-generator").value;
    if (body.generator === "grid") {
      body.rows = num("c-rows", "Rows");
      body.cols = num("c-cols", "Columns");
    } else {
      body.nodes = num("c-nodes", "Nodes");
    }
    body.width = num("c-width", "Width");
    body.height = num("c-height", "Height");
    Object.assign(body, { n_uavs: k, budget_min: bmin, budget_max: bmax });
    return body;
  }
  body.geojson = await readJsonFile("c-geojson", "GeoJSON area");
  const parts = $("c-launch").value.split(",").map((s) => Number(s.trim()));
  if (parts.length !== 2 || parts.some((v) => !isFinite(v))) throw new Error("Launch: give latitude, longitude, e.g. 47.3690, 8.5390");
  body.launch = parts;
  body.spacing = num("c-spacing", "Spacing");
  body.altitude = num("c-altitude", "Altitude");
  const n = Math.max(1, Math.round(k));
  body.budgets = Array.from({ length: n }, (_, i) => 60 * (n === 1 ? bmax : bmin + ((bmax - bmin) * i) / (n - 1)));
  return body;
}

async function loadPlanners() {
  planners = await api("/api/planners");
  ["c-planner", "p-planner"].forEach((id) => {
    const sel = $(id);
    sel.textContent = "";
    planners.forEach((p) => {
      const o = document.createElement("option");
      o.value = p.name;
      o.textContent = p.summary.length > 60 ? `${p.name}: ${p.summary.slice(0, 57)}...` : `${p.name}: ${p.summary}`;
      o.title = p.summary;
      sel.append(o);
    });
    if (planners.some((p) => p.name === "dp")) sel.value = "dp";
  });
}


// -- start ------------------------------------------------------------------------------------
function bindPlan() {
  plan = new PlanTool(map, {
    api,
    guarded,
    showMessage,
    errorText,
    saveBlob,
    setClickMode,
    onToggle: (on) => {
      if (!on) map.ensureGeo(!!S.proj);
      renderMap();
    },
    onCreated: async (st) => {
      showMessage(`Mission "${st.name}" planned: ${st.nodes} waypoints, ${st.uavs.length} UAVs. Check the routes, then Fly.`, "info");
      await loadMissions(st.mission);
      map.fit();
    },
    onStart: async (mid) => {
      if (S.mid !== mid) await loadMissions(mid);
      if (!(await confirmAction("Fly this plan now? Every UAV takes off.", "Fly"))) return;
      const st = await command("start", "Fly");
      if (st) {
        plan.toggle(false);
        showMessage("Flying: the UAVs take off.", "info");
      }
    },
  });
}

async function main() {
  bindControls();
  bindCreate();
  bindSightings();
  bindSettings();
  bindPlan();
  renderAll();
  renderAges();
  if (new URLSearchParams(location.search).has("token")) {
    // tokens never travel in URLs (logs, history, Referer): drop it and ask instead
    history.replaceState(null, "", location.pathname + location.hash);
    showMessage("A token in the page address is not used: enter it when asked.", "info");
  }
  try {
    const health = await api("/api/health");
    if (health.auth && !getToken()) await askToken("");
  } catch (err) {
    showMessage(`Server: ${errorText(err)}`);
  }
  await guarded(async () => map.setBasemaps(await api("/api/basemap")), "Base map");
  await guarded(loadPlanners, "Planners");
  await guarded(() => loadMissions(), "Missions");
  document.body.dataset.ready = "yes";
  setInterval(refreshMissionList, 10000);
  setInterval(() => {
    freshness();
    renderAges();
  }, 500);
}

window.__c2 = S; // for debugging from the console (and the browser tests)
window.__c2map = map;
window.__c2alerts = alerts;
main();
