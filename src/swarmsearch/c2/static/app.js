// The swarmsearch C2 page: map, fleet panel, charts and controls of one mission.
//
// Data: REST once per mission (instance, plans, visits, telemetry, events), then the
// WebSocket stream (state at 10 Hz and events); plans and visits are fetched again when a
// state message says they changed (plan_version, visited).

import { api, ApiError, getToken, setToken, setUnauthorizedHandler, streamHello, streamUrl } from "./api.js";
import { LineChart } from "./charts.js";
import { geometryRings, makeFrame } from "./geo.js";
import { MapView, STATUS_LABEL } from "./map.js";

// matplotlib tab10, the colours of the exported KML/GeoJSON tours
const COLOURS = ["#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f", "#bcbd22", "#17becf"];
const AIRBORNE = new Set(["flying", "holding", "rtl"]);
const TRAIL_POINTS = 400;
const $ = (id) => document.getElementById(id);

const S = {
  mid: null,
  missions: [],
  inst: null,
  proj: null,
  area: null,
  exclusions: null,
  spacing: 50,
  plans: new Map(), // version -> {reason, clock, routes}
  planVersion: 0,
  visits: new Map(), // node -> {uav, clock}
  state: null,
  trails: new Map(),
  headings: new Map(),
  battery: new Map(), // uav -> [[t, %]]
  coverage: [], // [[t, %]]
  ws: null,
  wsTimer: null,
  wsGen: 0,
  fetchingVisits: false,
  fetchingPlans: false,
  lastEventId: 0,
};

const map = new MapView($("map"));
const covChart = new LineChart($("chart-coverage"));
const batChart = new LineChart($("chart-battery"));

// -- messages ---------------------------------------------------------------------------------
function showMessage(text, kind = "error") {
  const box = $("messages");
  for (const el of box.children) {
    if (el.dataset.text === text) {
      box.removeChild(el);
    }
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
  while (box.children.length > 4) box.lastChild.remove();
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
    mid, inst: null, proj: null, area: null, exclusions: null, state: null,
    plans: new Map(), planVersion: 0, visits: new Map(), lastEventId: 0,
  });
  S.trails = new Map();
  S.headings = new Map();
  S.battery = new Map();
  S.coverage = [];
  $("events").textContent = "";
  if (!mid) {
    map.setScene(null);
    renderAll();
    return;
  }
  history.replaceState(null, "", `#m=${mid}`);
  const [inst, plans, visits, tel, events, state] = await Promise.all([
    api(`/api/missions/${mid}/instance`),
    api(`/api/missions/${mid}/plans`),
    api(`/api/missions/${mid}/visits`),
    api(`/api/missions/${mid}/telemetry?limit=100000`),
    api(`/api/missions/${mid}/events?limit=200&after=0`),
    api(`/api/missions/${mid}`),
  ]);
  if (S.mid !== mid) return; // the operator switched meanwhile
  setInstance(inst);
  plans.forEach(addPlan);
  visits.forEach((v) => S.visits.set(v.node, { uav: v.uav, clock: v.clock }));
  tel.forEach((r) => {
    if (!S.battery.has(r.uav)) S.battery.set(r.uav, []);
    S.battery.get(r.uav).push([r.clock, r.battery * 100]);
    if (!S.trails.has(r.uav)) S.trails.set(r.uav, []);
    S.trails.get(r.uav).push([r.x, r.y]);
  });
  S.trails.forEach((t, k) => S.trails.set(k, t.slice(-TRAIL_POINTS)));
  events.forEach(addEvent);
  onState(state);
  openStream(mid);
}

function setInstance(inst) {
  S.inst = inst;
  const n = inst.nodes.length;
  S.inst.starts = inst.starts || inst.budgets.map(() => inst.source);
  S.proj = inst.frame ? makeFrame(inst.frame) : null;
  S.area = S.proj && inst.frame.area ? geometryRings(inst.frame.area, S.proj) : null;
  S.exclusions = S.proj && inst.frame.exclusions ? geometryRings(inst.frame.exclusions, S.proj) : null;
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
  const routes = new Map(Object.entries(p.routes || {}).map(([k, r]) => [Number(k), r]));
  S.plans.set(p.version, { version: p.version, reason: p.reason, clock: p.clock, routes, home: p.home || [] });
  S.planVersion = Math.max(S.planVersion, p.version);
}

function addEvent(e) {
  if (e.id) S.lastEventId = Math.max(S.lastEventId, e.id);
  const li = document.createElement("li");
  const k = document.createElement("span");
  k.className = "ek";
  k.textContent = `${fmtClock(e.clock)} ${e.kind}`;
  li.append(k, document.createTextNode(` ${e.message}`));
  const ol = $("events");
  ol.prepend(li);
  while (ol.children.length > 200) ol.lastChild.remove();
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
  ws.onopen = () => {
    const hello = streamHello();
    if (hello) ws.send(hello);
  };
  ws.onmessage = (ev) => {
    if (gen !== S.wsGen) return;
    if (!got) setConn("live");
    got = true;
    let msg;
    try { msg = JSON.parse(ev.data); } catch { return; }
    if (typeof msg.seq === "number") {
      // a message already seen (sent again after a lag notice) is skipped
      if (!msg.snapshot && msg.type !== "ping" && S.lastSeq !== null && msg.seq <= S.lastSeq) return;
      S.lastSeq = Math.max(S.lastSeq ?? 0, msg.seq);
    }
    if (typeof msg.ts === "number") noteDelay(msg.ts);
    if (msg.type === "state") onState(msg);
    else if (msg.type === "lag") {
      showMessage(`The live stream fell behind${msg.missed ? ` (${msg.missed} messages skipped)` : ""}; the state was reloaded.`, "info");
      refreshHistory();
    } else if (msg.type === "event") {
      addEvent(msg);
      if (msg.level === "critical") showMessage(msg.message, "error");
      else if (["planner_fallback", "zone_crossing", "recovered"].includes(msg.kind)) showMessage(msg.message, "info");
    }
  };
  ws.onerror = () => {}; // the close handler explains
  ws.onclose = async () => {
    if (gen !== S.wsGen) return;
    setConn("offline", "reconnecting...");
    if (!got) {
      // refused before a message: find out why over REST (401 asks for the token)
      const ok = await guarded(() => api(`/api/missions/${mid}`), "Live stream");
      if (ok === undefined && gen === S.wsGen) setConn("offline", "stream refused");
    }
    if (gen !== S.wsGen) return;
    const wait = got ? 500 : Math.min(10000, Math.max(1000, delay * 2));
    S.wsTimer = setTimeout(() => {
      if (gen === S.wsGen) openStream(mid, wait);
    }, wait);
  };
}

// -- state ------------------------------------------------------------------------------------
function onState(st) {
  if (!S.inst || st.mission !== S.mid) return;
  const prev = S.state;
  S.state = st;
  const alarm = $("alarm");
  alarm.hidden = !st.degraded;
  if (st.degraded) alarm.textContent = `Mission degraded: ${st.failures} failed step(s) in a row — ${st.last_error || "see the events"}`;
  if (st.uavs.length > S.inst.budgets.length) refreshInstance();
  if (st.plan_version > S.planVersion) refreshPlans(st.plan_version);
  if (st.visited > S.visits.size + 1) refreshVisits();
  st.uavs.forEach((u) => {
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
  if (!prev || prev.state !== st.state) updateMissionOption(st);
  renderAll();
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
    if (mid === S.mid) visits.forEach((v) => S.visits.set(v.node, { uav: v.uav, clock: v.clock }));
  } catch (err) {
    showMessage(`Visits: ${errorText(err)}`);
  } finally {
    setTimeout(() => { S.fetchingVisits = false; }, 300);
  }
  if (mid === S.mid) renderAll();
}

// -- derived figures --------------------------------------------------------------------------
function currentPlan() {
  return S.plans.get(S.planVersion) || null;
}

/** What is left of UAV u's route: the plan's route from its next waypoint on. */
function remainingRoute(u) {
  const plan = currentPlan();
  if (!plan || !AIRBORNE.has(u.status) || u.status === "rtl") return [];
  const route = plan.routes.get(u.uav) || [];
  if (!route.length || u.next === null || u.next === undefined) return [];
  const tail = route.length - u.route_left;
  if (u.route_left > 0 && tail >= 0 && route[tail] === u.next) return route.slice(tail);
  const i = route.indexOf(u.next);
  return i >= 0 ? route.slice(i) : [];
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

function directHome(u) {
  const [sx, sy] = S.inst.nodes[S.inst.source];
  return Math.hypot(u.x - sx, u.y - sy) / S.inst.speed;
}

// -- rendering --------------------------------------------------------------------------------
function renderAll() {
  renderSummary();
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
  set("m-state", st.state, st.state);
  set("m-clock", fmtClock(st.clock));
  set("m-coverage", `${(st.coverage * 100).toFixed(1)} %`, st.coverage.toFixed(4));
  const replans = Math.max(0, st.plan_version - 1);
  set("m-replans", String(replans), replans);
  const plan = currentPlan();
  const recent = [...S.plans.values()].filter((p) => p.version > 1).sort((a, b) => b.version - a.version);
  if (plan && plan.version > 1) {
    const older = recent.slice(1, 4).map((p) => `v${p.version} ${p.reason}`).join(" · ");
    set("m-reason", `v${plan.version} at ${fmtClock(plan.clock)}: ${plan.reason}${older ? `  (before: ${older})` : ""}`);
  } else {
    set("m-reason", "no replan yet");
  }
}

function renderButtons() {
  const st = S.state ? S.state.state : null;
  $("btn-start").disabled = st !== "created";
  $("btn-pause").disabled = st !== "running";
  $("btn-resume").disabled = st !== "paused";
  $("btn-replan").disabled = st !== "running";
  $("btn-rtl-all").disabled = !(st === "running" || st === "paused");
  $("btn-abort").disabled = !st || st === "completed" || st === "aborted";
  $("btn-fault").disabled = !st || st === "completed" || st === "aborted";
  $("btn-export").disabled = !S.inst;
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
      o.value = String(u.uav);
      o.textContent = `UAV ${u.uav}`;
      sel.append(o);
    });
    if (keep) sel.value = keep;
  }
  const done = new Map();
  S.visits.forEach((v) => done.set(v.uav, (done.get(v.uav) || 0) + 1));
  const running = st.state === "running" || st.state === "paused";
  st.uavs.forEach((u, i) => {
    const row = box.children[i];
    row.dataset.status = u.status;
    row.dataset.x = u.x;
    row.dataset.y = u.y;
    row.dataset.battery = u.battery;
    const badge = row.querySelector(".status");
    badge.dataset.s = u.status;
    badge.textContent = STATUS_LABEL[u.status] || u.status;
    const pct = Math.max(0, Math.min(100, u.battery * 100));
    const fill = row.querySelector(".fill");
    fill.style.width = `${pct}%`;
    fill.className = `fill${pct < 20 ? " low" : pct < 40 ? " mid" : ""}`;
    row.querySelector(".bar").setAttribute("aria-valuenow", pct.toFixed(0));
    row.querySelector(".battxt").textContent = `${pct.toFixed(0)}% · ${(u.flight_left / 60).toFixed(1)} min`;
    const rem = remainingRoute(u).filter((n) => n !== S.inst.source).length;
    const d = done.get(u.uav) || 0;
    let home;
    if (u.status === "home" || u.status === "idle") home = "at home";
    else if (u.status === "lost") home = "no contact";
    else if (u.status === "depleted") home = "down";
    else if (u.status === "rtl") home = `home in ${fmtClock(directHome(u))} (direct)`;
    else home = `home in ${fmtClock(routeTime(u, remainingRoute(u)))} (direct ${fmtClock(directHome(u))})`;
    row.querySelector(".line2").textContent = `waypoints ${d}/${d + rem} · ${home} · ${fmtDist(u.x, u.y)}`;
    row.querySelector(".btn").disabled = !(running && (u.status === "flying" || u.status === "holding"));
  });
}

function fleetRow(k) {
  const row = document.createElement("div");
  row.className = "uav";
  row.dataset.uav = String(k);
  row.style.setProperty("--c", COLOURS[k % COLOURS.length]);
  row.innerHTML = `
    <span class="id" style="color:${COLOURS[k % COLOURS.length]}">${k}</span>
    <div class="line1">
      <span class="status"></span>
      <span class="bat"><span class="bar" role="meter" aria-label="battery of UAV ${k}" aria-valuemin="0" aria-valuemax="100"><span class="fill"></span></span><span class="battxt"></span></span>
    </div>
    <button type="button" class="btn warn small rtl-one">RTL</button>
    <div class="line2"></div>`;
  row.querySelector(".rtl-one").setAttribute("aria-label", `Return UAV ${k} to launch`);
  row.querySelector(".rtl-one").addEventListener("click", () => rtlOne(k));
  return row;
}

function renderMap() {
  if (!S.inst) {
    map.setScene(null);
    return;
  }
  const uavs = S.state ? S.state.uavs : [];
  const routes = new Map();
  const assigned = new Map();
  const visited = new Set(S.visits.keys());
  uavs.forEach((u) => {
    const r = remainingRoute(u);
    routes.set(u.uav, r);
    r.forEach((n) => {
      if (!visited.has(n) && n !== S.inst.source && !assigned.has(n)) assigned.set(n, u.uav);
    });
  });
  if (!S.state || S.state.state === "created") {
    // not flying yet: the whole plan is assigned
    const plan = currentPlan();
    if (plan) {
      plan.routes.forEach((r, k) => {
        routes.set(k, r);
        r.forEach((n) => n !== S.inst.source && assigned.set(n, k));
      });
    }
  }
  map.setScene({
    coords: S.inst.nodes,
    source: S.inst.source,
    spacing: S.spacing,
    area: S.area,
    exclusions: S.exclusions,
    proj: S.proj,
    visited,
    assigned,
    routes,
    uavs: S.state && S.state.state === "created" ? [] : uavs,
    trails: S.trails,
    headings: S.headings,
    colours: COLOURS,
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
    label: `UAV ${k}`,
    colour: COLOURS[k % COLOURS.length],
    points: p,
  }));
  batChart.setSeries(series);
}

// -- commands ---------------------------------------------------------------------------------
async function command(action, label) {
  if (!S.mid) return;
  const st = await guarded(() => api(`/api/missions/${S.mid}/${action}`, { method: "POST" }), label);
  if (st && st.type === "state") onState(st);
  return st;
}

async function rtlOne(k) {
  if (!(await confirmAction(`Return UAV ${k} to launch now? The others replan to cover its waypoints.`, `RTL UAV ${k}`))) return;
  const st = await guarded(() => api(`/api/missions/${S.mid}/uavs/${k}/rtl`, { method: "POST" }), `RTL UAV ${k}`);
  if (st) {
    onState(st);
    showMessage(`UAV ${k} is returning to launch.`, "info");
  }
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
  $("zoom-in").addEventListener("click", () => map.zoom(1.25));
  $("zoom-out").addEventListener("click", () => map.zoom(0.8));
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
    if (k !== "join") fault.uav = Number($("fault-uav").value);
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
    if (done) showMessage(`Fault injected: ${k}${fault.uav !== undefined ? ` on UAV ${fault.uav}` : ""}.`, "info");
  });

  $("export-form").addEventListener("submit", async (ev) => {
    ev.preventDefault();
    const fmt = $("export-format").value;
    await guarded(async () => {
      const resp = await api(`/api/missions/${S.mid}/export?format=${encodeURIComponent(fmt)}`, { raw: true });
      const blob = await resp.blob();
      const cd = resp.headers.get("Content-Disposition") || "";
      const m = /filename="([^"]+)"/.exec(cd);
      const a = document.createElement("a");
      a.href = URL.createObjectURL(blob);
      a.download = m ? m[1] : `mission-${S.mid}-${fmt}.zip`;
      document.body.append(a);
      a.click();
      a.remove();
      setTimeout(() => URL.revokeObjectURL(a.href), 10000);
    }, "Download");
  });

  const TILE_KEY = "swarmsearch-c2-tiles";
  const saved = localStorage.getItem(TILE_KEY) || "";
  $("tile-url").value = saved;
  map.setTileUrl(saved);
  map.onTileError = (url) => showMessage(`Map tiles could not be loaded from ${url}; the map still works without them.`);
  $("tile-form").addEventListener("submit", (ev) => {
    ev.preventDefault();
    const url = $("tile-url").value.trim();
    if (url && !/\{z\}.*\{x\}.*\{y\}/.test(url)) {
      showMessage("Tile URL: it needs {z}, {x} and {y}, e.g. https://tile.openstreetmap.org/{z}/{x}/{y}.png");
      return;
    }
    localStorage.setItem(TILE_KEY, url);
    map.setTileUrl(url);
    if (url && !S.proj) showMessage("Tiles are drawn only for missions made from a GeoJSON area.", "info");
  });
  $("tile-off").addEventListener("click", () => {
    localStorage.removeItem(TILE_KEY);
    $("tile-url").value = "";
    map.setTileUrl("");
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
  const sel = $("c-planner");
  sel.textContent = "";
  planners.forEach((p) => {
    const o = document.createElement("option");
    o.value = p.name;
    o.textContent = p.summary.length > 60 ? `${p.name}: ${p.summary.slice(0, 57)}...` : `${p.name}: ${p.summary}`;
    o.title = p.summary;
    sel.append(o);
  });
  if (planners.some((p) => p.name === "dp")) sel.value = "dp";
}

// -- start ------------------------------------------------------------------------------------
async function main() {
  bindControls();
  bindCreate();
  renderAll();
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
  await guarded(loadPlanners, "Planners");
  await guarded(() => loadMissions(), "Missions");
  document.body.dataset.ready = "yes";
  setInterval(refreshMissionList, 10000);
}

window.__c2 = S; // for debugging from the console
main();
