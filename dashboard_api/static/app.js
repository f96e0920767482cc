// clearmon dashboard: machines and bearings with their health as the monitors computed it:
// the bearing's state with its confirmation rule, a band of the state over time under the
// health index (thresholds, onset), the remaining useful life in the unit of its answer with
// its 10-90 % band and its source per point, per-indicator deviations marked as information,
// trend plots of MSB-SE beside envelope BPFO, RMS and kurtosis in the sensor's units, the
// Table 11 comparison (the paper's method or rank, ties and shared sensors shown), a time range
// and a state filter (with a historian each indicator plot, and the health and RUL plots
// together, ask again for what a zoom or the range shows: a rollup's mean with its min-max
// band, down to single windows), and live updates
// from the API's Server-Sent Events; the notifiers' alarms (active, acknowledged, cleared) with
// acknowledgement and shelving. No build step, no external resources, nothing the
// Content-Security-Policy forbids (no inline code, no eval).
"use strict";

// [name, label, how its unit follows from the sensor's unit]
const INDICATORS = [
  ["msb_se", "MSB-SE", "squared"],
  ["bpfo_envelope", "Envelope at BPFO", "unit"],
  ["rms", "RMS", "unit"],
  ["kurtosis", "Kurtosis", "none"],
];
const VELOCITY = ["velocity_rms", "Velocity RMS 10-1000 Hz (ISO 10816-3)", "mm/s"];
const HEALTH_SERIES = ["health_index", "rul_s", "rul_low_s", "rul_high_s", "state", "rul_source"];
const CODED = ["state", "rul_source"];
const STATES = ["learning", "ok", "watch", "alarm"]; // codes of the state series
const SOURCES = ["prior", "model"]; // codes of the rul_source series
const COLORS = { learning: "#9e9e9e", ok: "#2e7d32", watch: "#ef8f00", alarm: "#c62828" };
const SOURCE_COLORS = { prior: "#78909c", model: "#6a1b9a" };
const ACCELERATION = ["g", "m/s^2", "mm/s^2"];
const PAGE = 5000;
const MAX_PAGES = 20;
// With a historian the indicator plots ask for the visible range with a point budget about
// twice the plot's width in pixels, within these bounds, and ask again this long after a zoom.
const BUDGET_MIN = 1000;
const BUDGET_MAX = 2000;
const ZOOM_DEBOUNCE_MS = 300;
const REFRESH_MS = 15000;
const EMPTY_HINT_MS = 3000; // no monitor for this long: show what to run
const EMPTY_POLL_MS = 3000;
const MARGIN = { l: 62, r: 12, t: 30, b: 38 };
const CONFIG = { displaylogo: false, responsive: true };

const state = {
  machine: null,
  detail: null,
  source: null,
  comparison: null,
  method: "sign",
  pending: false,
  names: null,
  health: {}, // bearing -> latest health answer
  // bearing -> {x, health_index, rul_s, rul_low_s, rul_high_s, state, rul_source, hiLo, hiHi
  // (a rollup's health index min and max per bucket), resolution (s; null: the monitors'),
  // range ("all" or [from, to] ms)}
  hseries: {},
  hseq: 0, // health series requests so far (never reset: an answer's number is unique)
  hlatest: {}, // bearing -> the number of the request whose answer counts (others dropped)
  hzoom: {}, // bearing -> {key, timer}: the range a zoom waits to ask for
  htail: {}, // bearing -> its latest single windows {x, health_index, state} (rule counts)
  states: {}, // bearing -> state shown
  range: "all",
  started: Date.now(),
  emptyTimer: null,
};

function el(tag, attrs = {}, text = null) {
  const e = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs)) e.setAttribute(k, v);
  if (text !== null) e.textContent = text;
  return e;
}

function badge(s) {
  return el("span", { class: `badge ${s}`, "data-state": s }, s);
}

function fmt(v, digits = 3) {
  if (v === null || v === undefined || Number.isNaN(v)) return "n/a";
  const a = Math.abs(v);
  return a !== 0 && (a < 1e-2 || a >= 1e4) ? v.toExponential(2) : v.toFixed(digits);
}

// A level of the [health] section, as written in the config (2, 0.7 x 4 = 2.8).
function lvl(v) {
  return String(Math.round(v * 1000) / 1000);
}

// ---- units -------------------------------------------------------------------------------
function pretty(unit) {
  return unit.replace(/\^2\b/g, "²").replace(/\^3\b/g, "³");
}

function indicatorUnit(kind, sensorUnit) {
  if (kind === "none") return "dimensionless";
  if (kind === "mm/s") return "mm/s";
  const u = pretty(sensorUnit || "g");
  if (kind === "squared") return /[/^²³ ]/.test(u) ? `(${u})²` : `${u}²`;
  return u;
}

function sensorUnit(sensor) {
  const s = (state.detail?.sensors || []).find((x) => x.id === sensor);
  return s ? s.unit || "g" : "g";
}

// The unit of a remaining life: the one the text uses, chosen by the median's size.
const RUL_UNITS = [["s", 1, 120], ["min", 60, 7200], ["h", 3600, 172800], ["d", 86400, Infinity]];

function rulUnit(seconds) {
  const s = seconds === null || seconds === undefined ? 172800 : seconds;
  const [name, div] = RUL_UNITS.find(([, , below]) => s < below);
  return { name, div };
}

function num(v) {
  if (v === null || v === undefined) return "n/a";
  const a = Math.abs(v);
  return a >= 100 ? v.toFixed(0) : a >= 10 ? v.toFixed(1) : v.toFixed(2);
}

// ---- plumbing ----------------------------------------------------------------------------
function notice(text) {
  const n = document.getElementById("notice");
  n.textContent = text;
  n.hidden = !text;
}

async function getJSON(url) {
  const r = await fetch(url, { headers: { Accept: "application/json" } });
  if (!r.ok) {
    let msg = `${r.status}`;
    try { msg = (await r.json()).detail || msg; } catch (_) { /* not JSON */ }
    throw new Error(`${url}: ${msg}`);
  }
  return r.json();
}

function api(...parts) {
  return "/api/machines/" + parts.map(encodeURIComponent).join("/");
}

const hasPlotly = () => typeof Plotly !== "undefined";

// Plotly reads date strings as wall-clock times: the API's times are UTC, so are these.
function plotDate(ms) {
  return new Date(ms).toISOString().replace("T", " ").replace("Z", "");
}

function dateAxis(extra = {}) {
  return { type: "date", title: { text: "window start (UTC)", font: { size: 11 } }, ...extra };
}

// ---- machines list -------------------------------------------------------------------------
async function loadMachines() {
  const nav = document.getElementById("machines");
  let machines;
  try {
    machines = await getJSON("/api/machines");
  } catch (e) {
    notice(`Cannot list machines: ${e.message}`);
    return;
  }
  const names = machines.map((m) => m.machine).join(",");
  if (names === state.names) {
    for (const m of machines) {
      const p = document.getElementById(`alive-${m.machine}`);
      if (p) p.textContent = aliveText(m);
    }
    if (machines.length === 0) scheduleEmpty();
    return;
  }
  state.names = names;
  nav.replaceChildren();
  if (machines.length === 0) {
    nav.append(el("p", { class: "muted" }, "No monitor answers yet."));
    scheduleEmpty();
    return;
  }
  document.getElementById("empty").hidden = true;
  for (const m of machines) {
    const h = el("h3", { "data-machine": m.machine }, m.machine);
    if (m.machine === state.machine) h.classList.add("selected");
    h.addEventListener("click", () => selectMachine(m.machine));
    const ul = el("ul", { id: `nav-${m.machine}` });
    nav.append(h, el("p", { class: "muted", id: `alive-${m.machine}` }, aliveText(m)), ul);
  }
  const keep = machines.some((m) => m.machine === state.machine);
  await selectMachine(keep ? state.machine : machines[0].machine);
}

// No monitor: after EMPTY_HINT_MS since the page opened, say what to run; look again soon.
function scheduleEmpty() {
  const wait = Math.max(0, state.started + EMPTY_HINT_MS - Date.now());
  setTimeout(() => {
    if (state.names === "") document.getElementById("empty").hidden = false;
  }, wait);
  if (!state.emptyTimer) {
    state.emptyTimer = setTimeout(async () => {
      state.emptyTimer = null;
      await loadMachines();
    }, EMPTY_POLL_MS);
  }
}

function aliveText(m) {
  const alive = m.monitors.filter((x) => x.alive).length;
  return `${alive}/${m.monitors.length} monitor(s) alive`;
}

// ---- one machine ---------------------------------------------------------------------------
async function selectMachine(machine) {
  state.machine = machine;
  for (const h of document.querySelectorAll("nav h3")) {
    h.classList.toggle("selected", h.dataset.machine === machine);
  }
  let detail;
  try {
    detail = await getJSON(api(machine));
  } catch (e) {
    notice(e.message);
    return;
  }
  state.detail = detail;
  state.health = {};
  state.hseries = {};
  state.hlatest = {};
  state.htail = {};
  for (const z of Object.values(state.hzoom)) clearTimeout(z.timer);
  state.hzoom = {};
  state.states = {};
  const head = document.getElementById("machine-head");
  head.replaceChildren(
    el("h2", {}, `${detail.machine}`),
    el("p", { class: "muted" },
      `${detail.description} | speed ${fmt(detail.speed_rpm, 1)} rpm (${detail.speed_source}) | ` +
      `sensors: ${detail.sensors.map((s) => `${s.id} (${pretty(s.unit || "g")})`).join(", ")}`),
  );
  document.getElementById("controls").hidden = false;
  const box = document.getElementById("bearings");
  box.replaceChildren();
  const ul = document.getElementById(`nav-${machine}`);
  if (ul) ul.replaceChildren();
  for (const b of detail.bearings) {
    if (ul) {
      const li = el("li", { id: `nav-${machine}-${b.id}` });
      li.append(el("span", {}, `${b.id} `), badge("learning"));
      li.addEventListener("click", () =>
        document.getElementById(`bearing-${b.id}`).scrollIntoView({ behavior: "smooth" }));
      ul.append(li);
    }
    box.append(bearingCard(b));
  }
  await Promise.all(detail.bearings.map((b) => loadBearing(machine, b.id)));
  await Promise.all([loadComparison(machine), loadHealth(machine)]);
  await Promise.all(detail.bearings.map((b) => loadHealthTrend(machine, b.id)));
  await loadHealth(machine); // the rule's counts read the state series just loaded
  applyRange();
  applyFilter();
  connectEvents(machine);
  stamp();
}

function bearingCard(b) {
  const card = el("article", { class: "bearing", id: `bearing-${b.id}`, "data-state": "learning" });
  const h = el("h2", {});
  h.append(el("span", {}, `Bearing ${b.id}`), badge("learning"));
  h.lastChild.id = `state-${b.id}`;
  const f = b.frequencies;
  const facts = el("p", { class: "facts" },
    `${b.designation || ""} on shaft ${b.shaft}, heard by ${b.sensors.join(", ") || "no sensor"} | ` +
    `BPFO ${fmt(f.bpfo_hz, 2)} Hz, BPFI ${fmt(f.bpfi_hz, 2)} Hz, BSF ${fmt(f.bsf_hz, 2)} Hz, ` +
    `FTF ${fmt(f.ftf_hz, 2)} Hz`);
  const panel = el("div", { class: "health", id: `health-${b.id}` });
  panel.append(
    el("p", { class: "rule", id: `rule-${b.id}` }, "Bearing state: waiting for the monitor"),
    el("p", { class: "summary", id: `hsum-${b.id}` }, ""),
    el("div", { class: "hplots" }),
    stateLegend(),
  );
  panel.children[2].append(
    el("div", { class: "hplot", id: `hi-${b.id}` }),
    el("div", { class: "hplot", id: `rul-${b.id}` }),
  );
  panel.append(evidenceBlock(b.id));
  const per = el("div", { class: "perind", id: `perind-${b.id}` });
  const iso = el("p", { class: "facts iso", id: `iso-${b.id}` }, "");
  const plots = el("div", { class: "plots", id: `plots-${b.id}` });
  for (const [ind] of INDICATORS) plots.append(el("div", { class: "plot", id: `plot-${b.id}-${ind}` }));
  card.append(h, facts, panel, per, iso, plots);
  return card;
}

function stateLegend() {
  const p = el("p", { class: "legend muted" }, "Band under the index: the bearing's state per window: ");
  for (const s of STATES) {
    const k = el("span", { class: "key" });
    k.append(el("i", { class: `sw ${s}` }), document.createTextNode(s));
    p.append(k);
  }
  return p;
}

// A series: from the monitors page by page; from a historian (its answer says the
// `resolution_s` it served) in one answer of at most `opts.budget` points over
// [opts.from, opts.to] (ms, both optional), each point the mean with its bucket's min and max.
async function fetchTrend(machine, bearing, indicator, opts = {}) {
  const x = [];
  const y = [];
  const lo = [];
  const hi = [];
  const n = []; // windows behind each point (1 for a window)
  let cursor = null;
  let sensor = null;
  let resolution = null;
  for (let i = 0; i < MAX_PAGES; i++) {
    const q = new URLSearchParams({ indicator, limit: String(PAGE) });
    if (opts.budget) q.set("max_points", String(opts.budget));
    if (opts.from !== undefined && opts.from !== null) q.set("start", new Date(opts.from).toISOString());
    if (opts.to !== undefined && opts.to !== null) q.set("end", new Date(opts.to + 1).toISOString());
    if (opts.sensor) q.set("sensor", opts.sensor);
    if (cursor) q.set("cursor", cursor);
    const page = await getJSON(`${api(machine, "bearings", bearing, "trend")}?${q}`);
    for (const p of page.points) {
      x.push(p.time);
      y.push(p.value);
      lo.push(p.min === undefined ? p.value : p.min);
      hi.push(p.max === undefined ? p.value : p.max);
      n.push(p.count === undefined ? 1 : p.count);
    }
    sensor = page.sensor;
    if (page.resolution_s !== undefined) { resolution = page.resolution_s; break; }
    cursor = page.next;
    if (!cursor) break;
  }
  return { x, y, lo, hi, n, sensor, resolution };
}

function budgetOf(div) {
  const px = Math.round((div.clientWidth || 0) * 2);
  return Math.min(BUDGET_MAX, Math.max(BUDGET_MIN, px));
}

// "single windows", "1 min buckets", "1 h buckets", "1 d buckets" (resolution in s).
function resolutionText(s) {
  if (s === 0) return "single windows";
  if (s % 86400 === 0) return `${s / 86400} d buckets`;
  if (s % 3600 === 0) return `${s / 3600} h buckets`;
  if (s % 60 === 0) return `${s / 60} min buckets`;
  return `${s} s buckets`;
}

// A Plotly date-axis value (a UTC wall-clock string, or ms) as ms since the epoch.
function axisMs(v) {
  if (typeof v === "number") return v;
  let t = String(v).trim().replace(" ", "T");
  if (t.length === 10) t += "T00:00:00";
  return Date.parse(t.endsWith("Z") ? t : `${t}Z`);
}

// The mean line and, of a rollup, the band from each bucket's min to its max: a spike of
// one window stays the band's top however wide the bucket.
function indicatorTraces(ind, data) {
  const traces = [{ x: data.x, y: data.y, mode: "lines", name: ind,
    line: { color: "#1565c0", width: 1.5 } }];
  if (data.resolution) {
    traces.push(
      { x: data.x, y: data.lo, mode: "lines", line: { width: 0 }, name: "bucket min",
        hoverinfo: "skip", showlegend: false },
      { x: data.x, y: data.hi, mode: "lines", line: { width: 0 }, fill: "tonexty",
        fillcolor: "rgba(21, 101, 192, 0.22)", name: "bucket min-max", showlegend: false },
    );
  }
  return traces;
}

function indicatorDef(ind) {
  return INDICATORS.find((x) => x[0] === ind) || (ind === VELOCITY[0] ? VELOCITY : [ind, ind, "unit"]);
}

async function loadIndicator(machine, bearing, ind, shapes = []) {
  const [, label, kind] = indicatorDef(ind);
  const div = document.getElementById(`plot-${bearing}-${ind}`);
  let data;
  try {
    data = await fetchTrend(machine, bearing, ind, { budget: budgetOf(div) });
  } catch (e) {
    div.textContent = e.message;
    return;
  }
  if (!hasPlotly()) {
    div.textContent = `${label}: ${data.y.length} points (chart library unavailable)`;
    return;
  }
  const unit = indicatorUnit(kind, sensorUnit(data.sensor));
  div.dataset.unit = unit;
  div.dataset.label = label;
  div.dataset.sensor = data.sensor || "";
  markResolution(div, data);
  const layout = {
    title: { text: plotTitle(div), font: { size: 13 } },
    margin: MARGIN,
    xaxis: dateAxis(),
    yaxis: { exponentformat: "power", title: { text: unit, font: { size: 11 } } },
    showlegend: false,
    shapes,
  };
  await Plotly.newPlot(div, indicatorTraces(ind, data), layout, CONFIG);
  div.dataset.points = String(data.y.length);
  div.dataset.fetched = "all";
  div.on("plotly_relayout", (ev) => {
    markUserZoom(div, ev);
    onZoom(machine, bearing, ind, div, ev);
  });
}

function markResolution(div, data) {
  if (data.resolution === null) {
    delete div.dataset.resolution;
    delete div.dataset.budget;
  } else {
    div.dataset.resolution = String(data.resolution);
    div.dataset.budget = String(data.budget || budgetOf(div));
  }
}

// A zoom, a pan or the time range of a plot served by a historian: ask again for what is
// visible (both edges included), debounced; the monitors' plots keep what they hold.
function onZoom(machine, bearing, ind, div, ev) {
  if (div.dataset.resolution === undefined) return;
  let range;
  if (ev["xaxis.autorange"]) range = "all";
  else if (ev["xaxis.range[0]"] !== undefined) range = [ev["xaxis.range[0]"], ev["xaxis.range[1]"]];
  else if (Array.isArray(ev["xaxis.range"])) range = ev["xaxis.range"];
  else return;
  if (range !== "all") range = range.map(axisMs);
  const key = range === "all" ? "all" : range.join("/");
  if (key === div.dataset.fetched || key === div.dataset.wanted) return;
  div.dataset.wanted = key;
  clearTimeout(div.zoomTimer);
  div.zoomTimer = setTimeout(() => refetchIndicator(machine, bearing, ind, div, range, key),
    ZOOM_DEBOUNCE_MS);
}

async function refetchIndicator(machine, bearing, ind, div, range, key) {
  const budget = budgetOf(div);
  const opts = range === "all" ? { budget } : { budget, from: range[0], to: range[1] };
  let data;
  try {
    data = await fetchTrend(machine, bearing, ind, { ...opts, sensor: div.dataset.sensor });
  } catch (e) {
    notice(e.message);
    return;
  }
  if (div.dataset.wanted !== key) return; // a later zoom asked for another range
  data.budget = budget;
  markResolution(div, data);
  const xaxis = range === "all" ? { ...div.layout.xaxis, autorange: true }
    : { ...div.layout.xaxis, autorange: false, range: range.map(plotDate) };
  markShown(div, range);
  const layout = { ...div.layout, xaxis, title: { ...div.layout.title, text: plotTitle(div) } };
  await Plotly.react(div, indicatorTraces(ind, data), layout, CONFIG);
  div.dataset.points = String(data.y.length);
  div.dataset.fetched = key;
  delete div.dataset.wanted;
  fitY(div);
}

// The range a plot's data was asked for ("all" or [from, to] ms): what fitY and fitRul fit.
function markShown(div, range) {
  if (range === "all") {
    delete div.dataset.from;
    delete div.dataset.to;
  } else {
    div.dataset.from = String(range[0]);
    div.dataset.to = String(range[1]);
  }
}

function plotTitle(div) {
  const sensor = div.dataset.sensor ? `, ${div.dataset.sensor}` : "";
  const mono = div.dataset.mono ? `  (monotonicity ${div.dataset.mono})` : "";
  const r = div.dataset.resolution;
  const res = r === undefined ? "" : ` [${resolutionText(Number(r))}${r === "0" ? "" : ", band: min-max"}]`;
  return `${div.dataset.label}${sensor}${res}${mono}`;
}

async function loadBearing(machine, bearing) {
  await Promise.all(INDICATORS.map(([ind]) => loadIndicator(machine, bearing, ind)));
}

// The velocity RMS, once the bearing's record carries one, with its ISO 10816-3 boundaries.
async function ensureVelocityPlot(machine, bearing, iso) {
  const id = `plot-${bearing}-${VELOCITY[0]}`;
  if (document.getElementById(id) || !iso) return;
  const plots = document.getElementById(`plots-${bearing}`);
  if (!plots) return;
  plots.append(el("div", { class: "plot vplot", id }));
  const names = ["A/B", "B/C", "C/D"];
  const shapes = iso.limits_mm_s.map((y, i) => ({
    type: "line", xref: "paper", x0: 0, x1: 1, y0: y, y1: y,
    line: { color: ["#2e7d32", "#ef8f00", "#c62828"][i], width: 1, dash: "dot" }, name: names[i],
  }));
  await loadIndicator(machine, bearing, VELOCITY[0], shapes);
  const div = document.getElementById(id);
  if (div.data) {
    Plotly.relayout(div, { annotations: iso.limits_mm_s.map((y, i) => ({
      xref: "paper", x: 1, y, xanchor: "right", yanchor: "bottom", showarrow: false,
      font: { size: 10, color: "#555" }, text: `zone ${names[i]} ${y} mm/s` })) });
  }
  applyRange();
}

// ---- Table 11 ------------------------------------------------------------------------------
function comparisonQuery(method) {
  // the paper's method: Eq. (30) over 15 block means (the API's default); rank over every window
  return method === "rank" ? "method=rank&instants=0" : "method=sign";
}

function methodText(cmp) {
  const over = cmp.instants ? `${cmp.instants} instants, each the mean of one of ${cmp.instants} ` +
    "equal consecutive blocks of windows" : "every window";
  if (cmp.method === "sign") {
    return `Paper's method: sign monotonicity, Eq. (30) |#(dx > 0) - #(dx < 0)| / (K - 1), over ${over}; ` +
      "0 (none) to 1 (steady growth). Bold: the row's highest value at the precision shown; " +
      "several bold cells in a row (a green edge) are tied.";
  }
  return `Rank: |Spearman correlation| of the values with time, over ${over}; 0 to 1. ` +
    "Bold: the row's highest value at the precision shown; several bold cells are tied.";
}

async function loadComparison(machine) {
  let cmp;
  try {
    cmp = await getJSON(`${api(machine, "monotonicity")}?${comparisonQuery(state.method)}`);
  } catch (e) {
    notice(e.message);
    return;
  }
  if (cmp.method !== state.method) return; // a switch happened meanwhile
  state.comparison = cmp;
  const table = document.getElementById("comparison");
  table.dataset.method = cmp.method;
  table.dataset.instants = String(cmp.instants);
  document.getElementById("comparison-method").textContent = methodText(cmp);
  const head = el("tr", {});
  head.append(el("th", {}, "bearing"));
  for (const ind of cmp.indicators) head.append(el("th", {}, indicatorDef(ind)[1]));
  head.append(el("th", {}, "windows"));
  const rows = [head];
  for (const row of cmp.rows) {
    const tr = el("tr", { "data-bearing": row.bearing });
    tr.append(el("td", {}, row.bearing));
    const vals = cmp.indicators.map((i) => (row.cells[i] ? row.cells[i].value : null));
    const shown = vals.map((v) => (v === null ? null : Number(v.toFixed(3))));
    const best = Math.max(...shown.map((v) => (v === null ? -1 : v)));
    const ties = shown.filter((v) => v !== null && v === best).length;
    cmp.indicators.forEach((ind, j) => {
      const c = row.cells[ind];
      const td = el("td", { "data-indicator": ind, title: c ? `${c.n} points` : "" },
        vals[j] === null ? "n/a" : vals[j].toFixed(3));
      if (shown[j] !== null && shown[j] === best && best > 0) {
        td.classList.add("best");
        if (ties > 1) { td.classList.add("tie"); td.title += ", tied for the row's best"; }
      }
      tr.append(td);
      updateTitle(row.bearing, ind, vals[j], cmp);
    });
    const n = Math.max(0, ...Object.values(row.cells).map((c) => c.n));
    tr.append(el("td", { class: "n" }, String(n)));
    rows.push(tr);
  }
  table.replaceChildren(...rows);
  showSharing(cmp);
  document.getElementById("comparison-section").hidden = false;
}

// Which cells must repeat, from the machine's configuration: broadband values are a sensor's,
// and bearings of one shaft with the same lines on one sensor are one signal to it.
function sharing() {
  const bearings = state.detail ? state.detail.bearings : [];
  const first = (b) => [...b.sensors].sort()[0] || "";
  const groups = (key) => {
    const m = new Map();
    for (const b of bearings) {
      const k = key(b);
      if (k === null) continue;
      if (!m.has(k)) m.set(k, []);
      m.get(k).push(b);
    }
    return [...m.values()].filter((g) => g.length > 1);
  };
  const round = (v) => (v === null ? "n/a" : v.toPrecision(9));
  const broadband = groups((b) => first(b) || null);
  const lines = groups((b) => {
    const f = b.frequencies;
    if (!first(b) || f.bpfo_hz === null) return null;
    return [b.shaft, first(b), round(f.bpfo_hz), round(f.bpfi_hz), round(f.bsf_hz),
      round(f.ftf_hz), b.carrier_hz.map(round).join("/")].join("|");
  });
  return { broadband, lines, first };
}

function showSharing(cmp) {
  const ul = document.getElementById("comparison-notes");
  const { broadband, lines, first } = sharing();
  const items = [];
  const ids = (g) => g.map((b) => b.id).join(", ");
  const broad = cmp.indicators.filter((i) => i === "rms" || i === "kurtosis")
    .map((i) => indicatorDef(i)[1]).join(" and ");
  for (const g of broadband) {
    if (!broad) break;
    items.push(el("li", { "data-share": "sensor", "data-bearings": ids(g) },
      `${broad} are broadband values of sensor ${first(g[0])}: one series for ${ids(g)}, ` +
      "identical in every row (they cannot tell these bearings apart)."));
  }
  for (const g of lines) {
    const b = g[0];
    items.push(el("li", { "data-share": "lines", "data-bearings": ids(g) },
      `${ids(g)}: the same shaft (${b.shaft}) and the same fault frequencies (BPFO ` +
      `${fmt(b.frequencies.bpfo_hz, 2)} Hz) on sensor ${first(b)}: identical lines, so every ` +
      "indicator, and every cell, is the same for them; the monitor cannot say which one wears."));
  }
  ul.replaceChildren(...items);
}

function updateTitle(bearing, ind, value, cmp) {
  const div = document.getElementById(`plot-${bearing}-${ind}`);
  if (!div || !hasPlotly() || !div.data) return;
  const how = cmp.method === "sign" ? "sign" : "rank";
  div.dataset.mono = `${how} ${fmt(value, 2)}`;
  Plotly.relayout(div, { "title.text": plotTitle(div) });
}

// ---- health --------------------------------------------------------------------------------
const LEVELS = ["ok", "watch", "alarm"];

function levelOf(v, t) {
  return v > t.alarm ? 2 : v > t.watch ? 1 : 0;
}

// The single windows the rule's counts read: the plotted series when it holds them up to the
// latest answer, else the latest windows asked for apart (a rollup, a zoom into the past).
function countedSeries(bearing) {
  const s = state.hseries[bearing];
  if (s && reachesLatest(bearing, s)) return { s, plotted: true };
  const t = state.htail[bearing];
  return t && !t.pending ? { s: t, plotted: false } : null;
}

// Trailing windows since the last change of state that satisfy `test` (see countedSeries).
function trailing(bearing, test) {
  const c = countedSeries(bearing);
  if (!c) return null;
  const s = c.s;
  let n = 0;
  const last = s.state.length ? s.state[s.state.length - 1] : null;
  for (let i = s.x.length - 1; i >= 0; i--) {
    if (s.state[i] !== last) break;
    const v = s.health_index[i];
    if (v === null) continue; // no index in the window (e.g. a sensor fault)
    if (!test(v)) break;
    n += 1;
  }
  return n;
}

// Whether a bearing's plotted health series holds single windows up to its latest answer.
function reachesLatest(bearing, s) {
  if (s.resolution > 0) return false;
  if (s.range === "all") return true;
  const h = state.health[bearing];
  return !!(h && h.time && s.range[1] >= Date.parse(h.time));
}

function ruleText(bearing, h) {
  const t = h.thresholds;
  const hy = t.hysteresis;
  const rule = `Rule: rises to a level after ${t.confirm} consecutive windows above it ` +
    `(watch > ${lvl(t.watch)}, alarm > ${lvl(t.alarm)}); falls one level after ${t.clear} ` +
    `consecutive windows below ${lvl(hy)} x its level (watch < ${lvl(hy * t.watch)}, ` +
    `alarm < ${lvl(hy * t.alarm)}).`;
  if (h.state === "learning") {
    const why = h.note || `learning the baseline: ${h.baseline_windows}/${t.baseline_windows} ` +
      "windows; no state before it is complete";
    return [`${why}.`, rule, ""];
  }
  const level = LEVELS.indexOf(h.state);
  const now = [];
  if (level < 2) {
    const next = level === 0 ? t.watch : t.alarm;
    const up = trailing(bearing, (v) => levelOf(v, t) > level);
    if (up !== null) {
      now.push(`${up} of ${t.confirm} windows above ${lvl(next)} (to rise to ` +
        `${LEVELS[level + 1]})`);
    }
  }
  if (level > 0) {
    const floor = hy * (level === 2 ? t.alarm : t.watch);
    const down = trailing(bearing, (v) => v < floor);
    if (down !== null) {
      now.push(`${down} of ${t.clear} windows below ${lvl(floor)} (to fall to ` +
        `${LEVELS[level - 1]})`);
    }
  }
  const c = countedSeries(bearing);
  const where = c && !c.plotted ? "over the latest windows" : "in the plotted index";
  const counts = now.length ? `Now, ${where}: ${now.join("; ")}.`
    : state.hseries[bearing] && !c
      ? "(Window counts: when the plot holds single windows up to the latest.)" : "";
  return [`from the fused health index ${fmt(h.health_index, 2)}.`, rule, counts];
}

function rulText(h) {
  if (h.rul_s === null) return null;
  const u = rulUnit(h.rul_s);
  return {
    text: `RUL ${num(h.rul_s / u.div)} ${u.name} (10-90 %: ${num(h.rul_low_s / u.div)} - ` +
      `${num(h.rul_high_s / u.div)} ${u.name}, ${h.rul_source})`,
    value: h.rul_s / u.div,
    unit: u.name,
  };
}

// The monitors' window hop (s), from their parameters (null when none says).
function hopS() {
  const params = state.detail && state.detail.params ? Object.values(state.detail.params) : [];
  for (const p of params) {
    const hop = p && p.indicator ? Number(p.indicator.hop_s) : NaN;
    if (Number.isFinite(hop) && hop > 0) return hop;
  }
  return null;
}

// The latest single windows of a bearing's index and state, for the rule's counts where the
// plotted series does not hold them: the span of the longer of confirm and clear (and two
// windows more) before the latest answer, asked for with the smallest budget (single windows
// when the hop is what the monitors say). Dropped when not single windows, or on an error.
// Returns whether the tail changed (the rule is to be shown again).
async function loadTail(machine, bearing, h) {
  const s = state.hseries[bearing];
  const hop = hopS();
  const old = state.htail[bearing];
  if (!s || reachesLatest(bearing, s) || h.state === "learning" || !h.time || !hop) {
    delete state.htail[bearing];
    return old !== undefined;
  }
  if (old && old.time === h.time) return false; // asked for this answer already
  const gen = ++state.hseq;
  state.htail[bearing] = { time: h.time, gen, x: [], health_index: [], state: [], pending: true };
  const end = Date.parse(h.time);
  const n = Math.max(h.thresholds.confirm, h.thresholds.clear) + 2;
  const opts = { budget: BUDGET_MIN, from: end - n * hop * 1000, to: end };
  let tail = null;
  try {
    const [hi, st] = await Promise.all(["health_index", "state"].map((k) => fetchTrend(machine,
      bearing, k, opts)));
    const codes = new Map(st.x.map((x, i) => [Date.parse(x), st.y[i]]));
    const codeOf = (x) => (codes.has(Date.parse(x)) ? codes.get(Date.parse(x)) : null);
    const last = hi.x.length ? hi.x[hi.x.length - 1] : null;
    // single windows, the latest answer's own last (not a historian behind the monitor), in
    // its state, and as many as asked for (fewer: a hop not the monitors' real one)
    if (hi.resolution === 0 && st.resolution === 0 && last !== null &&
        Date.parse(last) === end && codeOf(last) === STATES.indexOf(h.state) &&
        hi.x.length >= n) {
      tail = { time: h.time, gen, x: hi.x, health_index: hi.y, state: hi.x.map(codeOf) };
    }
  } catch (e) {
    tail = null;
  }
  const cur = state.htail[bearing];
  if (state.machine !== machine || !cur || cur.gen !== gen) return false; // a newer one
  if (tail) state.htail[bearing] = tail;
  else delete state.htail[bearing];
  return true;
}

// The bearing's state, its rule and, over the plotted windows, how far the rule has come.
function showRule(bearing, h) {
  const [what, rule, counts] = ruleText(bearing, h);
  const r = document.getElementById(`rule-${bearing}`);
  r.replaceChildren(
    el("strong", {}, `Bearing state ${h.state.toUpperCase()}`),
    document.createTextNode(` ${what} `),
    el("span", { class: "muted" }, rule),
    document.createTextNode(counts ? ` ${counts}` : ""),
    // watch is the early warning, alarm the confirmed state: the answer says which
    el("span", { class: "meaning" }, h.confirmed === true || h.confirmed === false
      ? ` ${h.state}: ${h.meaning}.` : ""),
  );
  r.dataset.state = h.state;
}

async function loadHealth(machine) {
  if (!state.detail) return;
  await Promise.all(state.detail.bearings.map(async (b) => {
    let h;
    try {
      h = await getJSON(api(machine, "bearings", b.id, "health"));
    } catch (e) {
      return;
    }
    state.health[b.id] = h;
    showState(machine, b.id, h.state);
    const t = h.thresholds;
    showRule(b.id, h);
    // the rule's counts over the latest windows, when the plot does not hold them: shown
    // when they come (the panel does not wait for them)
    loadTail(machine, b.id, h).then((changed) => {
      if (changed && state.machine === machine && state.health[b.id]) {
        showRule(b.id, state.health[b.id]);
      }
    });
    const parts = [`Health index ${fmt(h.health_index, 2)} (watch ${t.watch}, alarm ${t.alarm}, ` +
      `failure ${t.failure_health_index}; dimensionless: robust-scale units of the baseline)`];
    if (h.onset_time) parts.push(`onset ${new Date(h.onset_time).toISOString().slice(0, 16).replace("T", " ")} UTC`);
    const rul = rulText(h);
    if (rul) parts.push(rul.text);
    const faults = Object.entries(h.sensor_faults).map(([s, f]) => `${s} ${f}`);
    if (faults.length) parts.push(`sensor faults: ${faults.join(", ")}`);
    const sum = document.getElementById(`hsum-${b.id}`);
    sum.textContent = parts.join(" | ");
    sum.dataset.state = h.state;
    if (rul) { sum.dataset.rul = String(rul.value); sum.dataset.rulUnit = rul.unit; }
    showIndicators(b.id, h);
    showIso(b.id, h);
    await ensureVelocityPlot(machine, b.id, h.iso10816);
    markHealth(b.id, h);
    const rdiv = document.getElementById(`rul-${b.id}`);
    if (rul && rdiv && state.hseries[b.id] && rdiv.dataset.unit && rdiv.dataset.unit !== rul.unit) {
      await drawRul(b.id); // the text's unit changed: the chart follows it
    }
  }));
  applyFilter();
}

// Per-indicator deviations and states: information, with their own reading of the rule.
function showIndicators(bearing, h) {
  const box = document.getElementById(`perind-${bearing}`);
  if (!h.indicators.length) { box.replaceChildren(); return; }
  const t = h.thresholds;
  const unitOf = (ind) => indicatorUnit(indicatorDef(ind)[2], sensorUnit(h.sensor));
  const cap = el("caption", {},
    "Per indicator (information only: each fused indicator's own deviation from its baseline, " +
    `judged alone by the same levels and rule; the bearing's state above follows the fused index)`);
  const head = el("tr", {});
  for (const c of ["indicator", "latest", "deviation", `own state (watch > ${lvl(t.watch)}, alarm > ${lvl(t.alarm)})`, "why"]) {
    head.append(el("th", {}, c));
  }
  const rows = [cap, head];
  for (const i of h.indicators) {
    const tr = el("tr", { "data-indicator": i.indicator });
    const own = i.state ? LEVELS.indexOf(i.state) : -1;
    const alone = i.deviation === null ? -1 : levelOf(i.deviation, t);
    let why = "";
    if (own >= 0 && alone >= 0 && own > alone) {
      const floor = t.hysteresis * (own === 2 ? t.alarm : t.watch);
      why = `held by hysteresis: falls after ${t.clear} windows below ${lvl(floor)}`;
    } else if (own >= 0 && alone > own) {
      why = `confirming: rises after ${t.confirm} windows above ${lvl(alone === 2 ? t.alarm : t.watch)}`;
    }
    const st = el("td", {});
    if (i.state) st.append(el("span", { class: `pill ${i.state}` }, i.state));
    tr.append(
      el("td", {}, indicatorDef(i.indicator)[1]),
      el("td", {}, i.latest === null ? "n/a" : `${fmt(i.latest, 3)} ${unitOf(i.indicator)}`),
      el("td", {}, i.deviation === null ? "n/a" : fmt(i.deviation, 2)),
      st,
      el("td", { class: "why" }, why),
    );
    rows.push(tr);
  }
  const table = el("table", { class: "indicators" });
  table.replaceChildren(...rows);
  box.replaceChildren(table);
}

function showIso(bearing, h) {
  const p = document.getElementById(`iso-${bearing}`);
  const z = h.iso10816;
  if (!z) { p.textContent = ""; return; }
  const [ab, bc, cd] = z.limits_mm_s;
  p.textContent = `ISO 10816-3: velocity RMS ${fmt(z.velocity_mm_s, 2)} mm/s, zone ${z.zone} ` +
    `(group ${z.group}, ${z.foundation} foundation; A/B ${ab}, B/C ${bc}, C/D ${cd} mm/s): ` +
    "information beside the bearing's state.";
  p.dataset.zone = z.zone;
}

function showState(machine, bearing, s) {
  state.states[bearing] = s;
  const el0 = document.getElementById(`state-${bearing}`);
  if (el0) el0.replaceWith(Object.assign(badge(s), { id: `state-${bearing}` }));
  const card = document.getElementById(`bearing-${bearing}`);
  if (card) card.dataset.state = s;
  const li = document.getElementById(`nav-${machine}-${bearing}`);
  if (li) { li.replaceChildren(el("span", {}, `${bearing} `), badge(s)); li.dataset.state = s; }
}

// The thresholds as horizontal lines and the onset as a vertical line on the health index plot.
function healthShapes(h) {
  const line = (y, color) => ({ type: "line", xref: "paper", yref: "y", x0: 0, x1: 1, y0: y, y1: y,
    line: { color, width: 1, dash: "dash" } });
  const shapes = [line(h.thresholds.watch, COLORS.watch), line(h.thresholds.alarm, COLORS.alarm)];
  if (h.onset_time) {
    shapes.push({ type: "line", yref: "paper", y0: 0, y1: 1, x0: h.onset_time, x1: h.onset_time,
      line: { color: "#6a1b9a", width: 2 }, name: "onset" });
  }
  return shapes;
}

function markHealth(bearing, h) {
  const div = document.getElementById(`hi-${bearing}`);
  if (!div || !hasPlotly() || !div.data) return;
  Plotly.relayout(div, { shapes: healthShapes(h) });
  div.dataset.onset = h.onset_time || "";
}

// The health series of a bearing over `range` ("all" or [from, to] in ms since the epoch):
// every window from the monitors; with a historian, within a point budget, the windows or the
// finest rollup that fits. The six series go on one time axis: a series served finer than the
// coarsest (its windows fitted the budget, another's did not) is merged into the coarser
// buckets (a value's mean, a code's worst), and a window or bucket missing from a series (no
// value there) is a gap in it.
async function fetchHealthSeries(machine, bearing, range, budget) {
  const opts = range === "all" ? { budget } : { budget, from: range[0], to: range[1] };
  let data = await Promise.all(HEALTH_SERIES.map((name) => fetchTrend(machine, bearing, name, opts)
    // a monitor older than the coded series (state, rul_source): drawn without them
    .catch((e) => { if (CODED.includes(name)) return null; throw e; })));
  const served = data.filter((d) => d && d.resolution !== null);
  const res = served.length ? Math.max(...served.map((d) => d.resolution)) : null;
  if (res === null) { // the monitors' series: one point per window in each, one axis already
    const x = data[0].x;
    data = data.map((d) => d || { x, y: x.map(() => null), lo: [], hi: [] });
    const s = { x, resolution: res, range, hiLo: data[0].lo, hiHi: data[0].hi };
    HEALTH_SERIES.forEach((name, i) => { s[name] = data[i].y; });
    return s;
  }
  // a historian's: a series without a value in a window or bucket has no point there
  const keyOf = (t) => (res ? Math.floor(Date.parse(t) / (res * 1000)) : Date.parse(t));
  const times = new Map();
  for (const d of data) if (d) d.x.forEach((t) => { const k = keyOf(t); if (!times.has(k)) times.set(k, t); });
  const keys = [...times.keys()].sort((a, b) => a - b);
  const at = new Map(keys.map((k, i) => [k, i]));
  const s = { x: keys.map((k) => times.get(k)), resolution: res, range };
  const merge = (d, field, how) => {
    const acc = keys.map(() => []);
    if (d) {
      d.x.forEach((t, i) => {
        const v = d[field][i];
        if (v !== null) acc[at.get(keyOf(t))].push([v, d.n[i]]);
      });
    }
    return acc.map((vs) => (vs.length ? how(vs) : null));
  };
  // a bucket's mean from finer ones: weighted by the windows behind each
  const mean = (vs) => vs.reduce((a, [v, w]) => a + v * w, 0) / vs.reduce((a, [, w]) => a + w, 0);
  const max = (vs) => Math.max(...vs.map(([v]) => v));
  const min = (vs) => Math.min(...vs.map(([v]) => v));
  HEALTH_SERIES.forEach((name, i) => {
    s[name] = merge(data[i], "y", CODED.includes(name) ? max : mean);
  });
  s.hiLo = merge(data[0], "lo", min);
  s.hiHi = merge(data[0], "hi", max);
  return s;
}

// A later request for the bearing (or another machine) makes this one's answer stale.
function healthRequest(bearing) {
  state.hseq += 1;
  state.hlatest[bearing] = state.hseq;
  return state.hseq;
}

// The bearing's health series over `range`, drawn on both plots; false when the answer was
// dropped (stale, or an error: shown as a notice over a drawn plot, in place of a new one).
async function loadHealthTrend(machine, bearing, range = "all") {
  const hi = document.getElementById(`hi-${bearing}`);
  const gen = healthRequest(bearing);
  const budget = budgetOf(hi);
  let s;
  try {
    s = await fetchHealthSeries(machine, bearing, range, budget);
  } catch (e) {
    if (state.machine !== machine || state.hlatest[bearing] !== gen) return false;
    if (hi.data) notice(e.message);
    else hi.textContent = e.message;
    return false;
  }
  // a later zoom asked for another range, or another machine is shown
  if (state.machine !== machine || state.hlatest[bearing] !== gen) return false;
  state.hseries[bearing] = s;
  for (const div of [hi, document.getElementById(`rul-${bearing}`)]) {
    markShown(div, range);
    div.dataset.fetched = range === "all" ? "all" : range.join("/");
    if (s.resolution === null) {
      delete div.dataset.resolution;
      delete div.dataset.budget;
    } else {
      div.dataset.resolution = String(s.resolution);
      div.dataset.budget = String(budget);
    }
  }
  if (!hasPlotly()) {
    hi.textContent = `health index: ${s.x.length} points (chart library unavailable)`;
    return true;
  }
  await drawHi(bearing);
  await drawRul(bearing);
  for (const div of [hi, document.getElementById(`rul-${bearing}`)]) {
    if (!div.dataset.zoom) {
      div.dataset.zoom = "1";
      div.on("plotly_relayout", (ev) => {
        markUserZoom(div, ev);
        onHealthZoom(bearing, ev);
      });
    }
  }
  return true;
}

function rangeKey(range) {
  return range === "all" ? "all" : range.join("/");
}

// The x range a relayout event asks for: "all", [from, to] in ms, or null (no x change).
function zoomRange(ev) {
  let range;
  if (ev["xaxis.autorange"]) return "all";
  if (ev["xaxis.range[0]"] !== undefined) range = [ev["xaxis.range[0]"], ev["xaxis.range[1]"]];
  else if (Array.isArray(ev["xaxis.range"])) range = ev["xaxis.range"];
  else return null;
  return range.map(axisMs);
}

// A zoom, a pan or the time range on a bearing's health or RUL plot served by a historian:
// both plots ask again for the visible range, debounced (the last zoom wins: an answer to an
// earlier one is dropped); the monitors' series stay as they are.
function onHealthZoom(bearing, ev) {
  const s = state.hseries[bearing];
  if (!s || s.resolution === null) return;
  const range = zoomRange(ev);
  if (range === null) return;
  const key = rangeKey(range);
  const z = state.hzoom[bearing] || (state.hzoom[bearing] = { key: null, timer: null });
  if (key === z.key) return; // already waiting for it
  clearTimeout(z.timer);
  healthRequest(bearing); // whatever is in flight is for another range now
  if (key === rangeKey(s.range)) { // back to what is drawn
    z.key = null;
    return;
  }
  z.key = key;
  const machine = state.machine;
  z.timer = setTimeout(async () => {
    if (state.machine !== machine || z.key !== key) return;
    const ok = await loadHealthTrend(machine, bearing, range);
    if (z.key === key) z.key = null;
    const h = state.health[bearing];
    if (ok && h) {
      showRule(bearing, h);
      if (await loadTail(machine, bearing, h) && state.machine === machine) showRule(bearing, h);
    }
  }, ZOOM_DEBOUNCE_MS);
}

// The x axis of a health plot whose series were asked for a range: that range, fixed.
function xRange(s) {
  return s.range === "all" ? {} : { autorange: false, range: s.range.map(plotDate) };
}

function hopMs(x) {
  if (x.length < 2) return 1000;
  const d = [];
  for (let i = Math.max(1, x.length - 50); i < x.length; i++) d.push(Date.parse(x[i]) - Date.parse(x[i - 1]));
  d.sort((a, b) => a - b);
  return d[Math.floor(d.length / 2)] || 1000;
}

async function drawHi(bearing) {
  const hi = document.getElementById(`hi-${bearing}`);
  const s = state.hseries[bearing];
  const h = state.health[bearing];
  const names = s.state.map((c) => (c === null ? "no health" : STATES[c]));
  const band = s.resolution > 0 ? [ // a rollup: each bucket's min to max, a spike kept
    { x: s.x, y: s.hiLo, mode: "lines", line: { width: 0 }, name: "bucket min", yaxis: "y",
      hoverinfo: "skip", showlegend: false },
    { x: s.x, y: s.hiHi, mode: "lines", line: { width: 0 }, fill: "tonexty", yaxis: "y",
      fillcolor: "rgba(21, 101, 192, 0.22)", name: "bucket min-max", showlegend: false },
  ] : [];
  const res = s.resolution === null ? "" : ` [${resolutionText(s.resolution)}` +
    `${s.resolution ? ", band: min-max; state: worst per bucket" : ""}]`;
  const traces = [
    { x: s.x, y: s.health_index, mode: "lines", name: "health index",
      line: { color: "#1565c0", width: 1.5 }, yaxis: "y" },
    { type: "bar", x: s.x, y: s.x.map(() => 1), yaxis: "y2", name: "state", width: hopMs(s.x),
      marker: { color: names.map((n) => COLORS[n] || "#eeeeee"), line: { width: 0 } },
      customdata: s.state, text: names, hovertemplate: "%{x}: %{text}<extra></extra>" },
    ...band,
  ];
  await Plotly.react(hi, traces, {
    title: { text: `Health index (dashed: watch, alarm; purple: onset)${res}`, font: { size: 13 } },
    margin: { ...MARGIN, b: 62 }, xaxis: dateAxis({ anchor: "y2", ...xRange(s) }),
    showlegend: false, bargap: 0, uirevision: rangeKey(s.range),
    yaxis: { domain: [0.2, 1], title: { text: "index (dimensionless)", font: { size: 11 } },
      rangemode: "tozero" },
    yaxis2: { domain: [0, 0.12], range: [0, 1], showticklabels: false, fixedrange: true,
      title: { text: "state", font: { size: 10 } } },
    shapes: h ? healthShapes(h) : [],
  }, CONFIG);
  hi.dataset.points = String(s.health_index.length);
  hi.dataset.onset = h && h.onset_time ? h.onset_time : "";
  fitY(hi);
}

// The RUL in the unit of the text's answer, the median coloured by its source, the y range
// on the band of the recent answers (an older answer far above, e.g. the prior's years, is
// noted instead of squashing the rest).
async function drawRul(bearing) {
  const rul = document.getElementById(`rul-${bearing}`);
  const s = state.hseries[bearing];
  const h = state.health[bearing];
  const u = rulUnit(h ? h.rul_s : null);
  const conv = (ys) => ys.map((v) => (v === null ? null : v / u.div));
  const med = conv(s.rul_s);
  const bySource = (k) => med.map((v, i) => (s.rul_source[i] === k ? v : null));
  const q = h && h.thresholds ? h.thresholds.rul_quantile : 0.5;
  const answer = q === undefined || q === 0.5 ? "median" : `${Math.round(q * 100)} % quantile`;
  const traces = [
    { x: s.x, y: conv(s.rul_low_s), mode: "lines", line: { width: 0 }, name: "10 %",
      showlegend: false, hoverinfo: "skip" },
    { x: s.x, y: conv(s.rul_high_s), mode: "lines", line: { width: 0 }, fill: "tonexty",
      fillcolor: "rgba(33, 150, 243, 0.18)", name: "10-90 % band" },
    { x: s.x, y: bySource(0), mode: "lines+markers", name: `${answer}: life prior`,
      line: { color: SOURCE_COLORS.prior, width: 1.5 }, marker: { size: 4 } },
    { x: s.x, y: bySource(1), mode: "lines+markers", name: `${answer}: degradation model`,
      line: { color: SOURCE_COLORS.model, width: 1.5 }, marker: { size: 4, symbol: "diamond" } },
  ];
  const unknown = bySource(null);
  if (unknown.some((v) => v !== null)) { // a monitor that serves no rul_source series
    traces.push({ x: s.x, y: unknown, mode: "lines", name: `${answer} (source not served)`,
      line: { color: "#1565c0", width: 1.5 } });
  }
  await Plotly.react(rul, traces, {
    title: { text: `Remaining useful life (${u.name}): ${answer} by source, 10-90 % band`,
      font: { size: 13 } },
    margin: { ...MARGIN, b: 62 }, xaxis: dateAxis(xRange(s)),
    // a redraw with new windows keeps a zoom (Plotly keeps what the user changed while
    // uirevision stays); the series of another range replace it
    uirevision: rangeKey(s.range),
    yaxis: { title: { text: `RUL (${u.name})`, font: { size: 11 } }, rangemode: "tozero" },
    showlegend: true, legend: { orientation: "h", x: 0, y: -0.32, yanchor: "top", font: { size: 10 } },
  }, CONFIG);
  rul.dataset.unit = u.name;
  rul.dataset.div = String(u.div);
  rul.dataset.points = String(med.length);
  fitRul(rul);
}

// ---- time range and filter -----------------------------------------------------------------
// The latest window (ms): the latest health answers' windows and the plots' last points (of
// a rollup, a bucket's start: up to a bucket before the latest window, which the answers know).
function latestMs() {
  let end = -Infinity;
  for (const h of Object.values(state.health)) {
    if (h && h.time) end = Math.max(end, Date.parse(h.time));
  }
  for (const div of document.querySelectorAll(".plot, .hplot")) {
    if (!div.data) continue;
    for (const tr of div.data) {
      const n = tr.x ? tr.x.length : 0;
      if (n) end = Math.max(end, Date.parse(tr.x[n - 1]));
    }
  }
  return Number.isFinite(end) ? end : null;
}

function visible(div) {
  const r = div.dataset.from ? [Number(div.dataset.from), Number(div.dataset.to)] : null;
  return (x) => !r || (Date.parse(x) >= r[0] && Date.parse(x) <= r[1]);
}

// The y range of a plot over its visible points (its x range), padded.
function fitY(div) {
  if (!div.data || !div.data.length) return;
  const inside = visible(div);
  // an indicator's min-max band counts (its spikes stay in view); the state band does not
  const trs = div.id.startsWith("hi-") ? div.data.filter((tr) => tr.yaxis === "y") : div.data;
  const ys = trs.flatMap((tr) => tr.y.filter((v, i) => v !== null && Number.isFinite(v) && inside(tr.x[i])));
  if (!ys.length || !div.dataset.from) {
    Plotly.relayout(div, { "yaxis.autorange": true });
    return;
  }
  let lo = Math.min(...ys);
  let hi = Math.max(...ys);
  const pad = (hi - lo) * 0.08 || Math.abs(hi) * 0.05 || 1;
  lo = div.id.startsWith("hi-") ? Math.min(0, lo - pad) : lo - pad;
  Plotly.relayout(div, { "yaxis.range": [lo, hi + pad] });
}

function fitRul(div) {
  if (!div.data) return;
  const inside = visible(div);
  const high = div.data[1];
  const xs = high.x.map((x, i) => [x, i]).filter(([x, i]) => inside(x) && high.y[i] !== null);
  const recent = xs.slice(-Math.max(10, Math.ceil(xs.length / 10)));
  const top = Math.max(0, ...recent.map(([, i]) => high.y[i]));
  const ann = [];
  if (top > 0) {
    const older = Math.max(0, ...xs.map(([, i]) => high.y[i]));
    if (older > top * 1.15) {
      const sec = older * Number(div.dataset.div);
      const u = rulUnit(sec);
      ann.push({ xref: "paper", yref: "paper", x: 1, y: 1, xanchor: "right", yanchor: "top",
        showarrow: false, font: { size: 10, color: "#555" },
        text: `earlier answers above the scale (band up to ${num(sec / u.div)} ${u.name})` });
    }
    Plotly.relayout(div, { "yaxis.range": [0, top * 1.15], annotations: ann });
  } else {
    Plotly.relayout(div, { "yaxis.autorange": true, annotations: ann });
  }
  div.dataset.ymax = String(top * 1.15);
}

// The plots a zoom moves together: a bearing's health index and RUL plots; any other alone.
function zoomPartners(div) {
  const m = /^(hi|rul)-(.*)$/.exec(div.id);
  if (!m) return [div];
  return [`hi-${m[2]}`, `rul-${m[2]}`].map((id) => document.getElementById(id)).filter(Boolean);
}

// A zoom or a pan by the user (not the time range's own relayout: its range is the one the
// time range applied last): kept
// through the refreshes that live records bring, until the time range is chosen again or
// the plot is reset (double-click: autorange); a health index plot and its RUL plot move
// together.
function markUserZoom(div, ev) {
  const range = zoomRange(ev);
  if (range === null) return;
  const key = rangeKey(range);
  if (range !== "all" && key === div.dataset.applied) return; // the time range's own
  const partners = zoomPartners(div);
  if (range === "all") { // a reset (double-click): the time range again, at once
    for (const d of partners) delete d.dataset.userZoom;
    if (state.range !== "all") {
      const end = latestMs();
      for (const d of partners) if (d.data) applyRangeTo(d, end);
      return;
    }
  }
  for (const d of partners) {
    if (range !== "all") d.dataset.userZoom = "1";
    if (!d.data) continue;
    // the health plots' y axes fit what they show (and keep it through redraws)
    if (zoomPartners(d).length > 1) {
      markShown(d, range);
      fitPlot(d);
    }
    // the partner shows the same range (once: its own event finds this one there already)
    if (d === div || shownKey(d) === key) continue;
    Plotly.relayout(d, range === "all" ? { "xaxis.autorange": true }
      : { "xaxis.range": range.map(plotDate) });
  }
}

// The x range a plot shows, as rangeKey writes it.
function shownKey(div) {
  const ax = div.layout && div.layout.xaxis;
  if (!ax || ax.autorange || !Array.isArray(ax.range)) return "all";
  return rangeKey(ax.range.map(axisMs));
}

// Every plot's x range from the time range select. `keepZoom` (a refresh after live records,
// a new plot) leaves the plots the user zoomed as they are; choosing a range resets them.
function applyRange(keepZoom = true) {
  if (!hasPlotly()) return;
  const end = latestMs();
  for (const div of document.querySelectorAll(".plot, .hplot")) {
    if (keepZoom && div.dataset.userZoom) continue;
    delete div.dataset.userZoom;
    if (div.data) applyRangeTo(div, end);
  }
  document.getElementById("range").dataset.end = end === null ? "" : String(end);
}

// One plot's x range from the time range select, ending at `end` (ms; null: automatic).
function applyRangeTo(div, end) {
  const span = state.range === "all" ? null : Number(state.range) * 1000;
  if (span === null || end === null) {
    markShown(div, "all");
    div.dataset.applied = "all";
    Plotly.relayout(div, { "xaxis.autorange": true });
  } else {
    markShown(div, [end - span, end]);
    div.dataset.applied = rangeKey([end - span, end]);
    Plotly.relayout(div, { "xaxis.range": [plotDate(end - span), plotDate(end)] });
  }
  fitPlot(div);
}

function fitPlot(div) {
  if (div.id.startsWith("rul-")) fitRul(div); else fitY(div);
}

function applyFilter() {
  const shown = new Set([...document.querySelectorAll("#state-filter input:checked")].map((i) => i.value));
  let n = 0;
  const cards = document.querySelectorAll("#bearings .bearing");
  for (const card of cards) {
    const s = card.dataset.state || "learning";
    card.hidden = !shown.has(s);
    if (!card.hidden) n += 1;
    const li = document.getElementById(`nav-${state.machine}-${card.id.slice(8)}`);
    if (li) li.classList.toggle("filtered", card.hidden);
  }
  document.getElementById("filter-note").textContent =
    `showing ${n} of ${cards.length} bearings` + (n < cards.length ? " (the others are filtered out)" : "");
}

// ---- live updates --------------------------------------------------------------------------
function extendHealth(rec) {
  const h = rec.health;
  const s = state.hseries[rec.bearing];
  if (!h || !s) return;
  state.dirty = state.dirty || new Set();
  if (s.resolution > 0) { // a rollup takes no single window: asked again on the refresh
    state.dirty.add(rec.bearing);
    return;
  }
  const n = s.x.length;
  if (n && s.x[n - 1] === rec.time) return; // the other sensor's record of the window
  const put = (v) => (v === null || v === undefined ? null : v);
  s.x.push(rec.time);
  s.health_index.push(put(h.health_index));
  if (s.hiLo) { s.hiLo.push(put(h.health_index)); s.hiHi.push(put(h.health_index)); }
  s.rul_s.push(put(h.rul_s));
  s.rul_low_s.push(put(h.rul_low_s));
  s.rul_high_s.push(put(h.rul_high_s));
  s.state.push(STATES.indexOf(h.state));
  s.rul_source.push(h.rul_source ? SOURCES.indexOf(h.rul_source) : null);
  state.dirty.add(rec.bearing);
}

function connectEvents(machine) {
  if (state.source) state.source.close();
  const live = document.getElementById("live");
  const src = new EventSource(api(machine, "events"));
  state.source = src;
  src.onopen = () => { live.textContent = "live"; live.className = "live on"; };
  src.onerror = () => { live.textContent = "reconnecting"; live.className = "live off"; };
  src.addEventListener("indicators", (ev) => {
    const rec = JSON.parse(ev.data);
    if (rec.machine !== state.machine || !hasPlotly()) return;
    for (const ind of [...INDICATORS.map((x) => x[0]), VELOCITY[0]]) {
      const div = document.getElementById(`plot-${rec.bearing}-${ind}`);
      if (!div || !div.data || div.dataset.sensor !== rec.sensor) continue;
      Plotly.extendTraces(div, { x: [[rec.time]], y: [[rec.indicators[ind]]] }, [0]);
      div.dataset.points = String(div.data[0].x.length);
    }
    extendHealth(rec);
    stamp();
    scheduleRefresh();
  });
  src.addEventListener("health_state", (ev) => {
    const change = JSON.parse(ev.data);
    if (change.machine !== state.machine) return;
    showState(change.machine, change.bearing, change.state);
    applyFilter();
    stamp();
    setTimeout(loadAlarms, 300); // the notifier journals the same change: show its alarm
  });
}

// After records arrive: redraw the health plots that grew, then the answers and the table.
function scheduleRefresh() {
  if (state.pending) return;
  state.pending = true;
  setTimeout(async () => {
    state.pending = false;
    if (!state.machine) return;
    const dirty = [...(state.dirty || [])];
    state.dirty = new Set();
    await loadHealth(state.machine);
    for (const b of dirty) {
      const s = state.hseries[b];
      if (!s) continue;
      if (s.resolution > 0) { // a rollup: the range again, with the new windows in it
        // (not while a zoom waits for its own answer: that one holds them)
        if (!(state.hzoom[b] && state.hzoom[b].key)) await loadHealthTrend(state.machine, b, s.range);
        continue;
      }
      await drawHi(b);
      await drawRul(b);
    }
    await loadHealth(state.machine); // counts of the rule over the grown series
    await loadComparison(state.machine);
    applyRange();
  }, 2000);
}

function stamp() {
  document.getElementById("updated").textContent = `updated ${new Date().toLocaleTimeString()}`;
}

// ---- alarms (the notifiers' journal: GET /api/alarms, POST .../ack, .../shelve) -----------
const ALARM_POLL_MS = 4000;
const ALARM_LIMIT = 100;
const EVIDENCE_ROUTE = "/api/machines/{machine}/bearings/{bearing}/evidence";
const SHELVE_FOR = [["3600", "1 hour"], ["28800", "8 hours"], ["86400", "1 day"], ["604800", "1 week"]];
const ACTIONS = { ack: "acknowledge", shelve: "shelve" };

const alarms = {
  busy: false,
  again: false,
  forms: new Map(), // alarm id -> its open form's row (kept across refreshes)
  evidence: null, // whether the API serves the evidence route (from /openapi.json)
  list: [],
};

// A time of the API (ISO 8601, UTC) as the page shows it: "2024-05-01 00:00:20 UTC".
function utc(iso) {
  if (!iso) return "";
  return new Date(iso).toISOString().slice(0, 19).replace("T", " ") + " UTC";
}

function alarmRul(a) {
  if (a.rul_s === null || a.rul_s === undefined) return "n/a";
  const u = rulUnit(a.rul_s);
  const band = a.rul_low_s === null || a.rul_high_s === null ? "" :
    ` (${num(a.rul_low_s / u.div)} - ${num(a.rul_high_s / u.div)} ${u.name})`;
  return `${num(a.rul_s / u.div)} ${u.name}${band}`;
}

// The message of an answer that is not 2xx, readable: "409: conflict: alarm ... is cleared".
async function failure(r) {
  let detail = r.statusText || "";
  try {
    const body = await r.json();
    if (typeof body.detail === "string") detail = body.detail;
    else if (Array.isArray(body.detail)) detail = body.detail.map((d) => d.msg || String(d)).join("; ");
  } catch (_) { /* not JSON */ }
  const why = {
    401: "sign in again (the token is missing or wrong)",
    403: "refused by the API",
    404: "unknown alarm",
    409: "conflict",
    422: "not accepted",
    502: "the notifier answered with an error",
    503: "no notifier available",
    504: "no notifier answered in time",
  }[r.status];
  return `${r.status}${why ? ` (${why})` : ""}: ${detail}`;
}

async function evidenceServed() {
  if (alarms.evidence !== null) return alarms.evidence;
  try {
    const r = await fetch("/openapi.json", { headers: { Accept: "application/json" } });
    alarms.evidence = r.ok ? Boolean((await r.json()).paths?.[EVIDENCE_ROUTE]) : false;
  } catch (_) {
    alarms.evidence = false;
  }
  return alarms.evidence;
}

function alarmQuery() {
  const q = new URLSearchParams({ state: document.getElementById("alarm-state").value,
    limit: String(ALARM_LIMIT) });
  const since = document.getElementById("alarm-since").value;
  if (since !== "all") q.set("since", new Date(Date.now() - Number(since) * 1000).toISOString());
  return q;
}

async function loadAlarms() {
  if (alarms.busy) { alarms.again = true; return; }
  alarms.busy = true;
  try {
    const r = await fetch(`/api/alarms?${alarmQuery()}`, { headers: { Accept: "application/json" } });
    if (!r.ok) {
      alarmMessage(`Cannot list alarms: ${await failure(r)}`);
      return;
    }
    const body = await r.json();
    await evidenceServed();
    showAlarms(body);
  } catch (e) {
    alarmMessage(`Cannot list alarms: ${e.message}`);
  } finally {
    alarms.busy = false;
    if (alarms.again) { alarms.again = false; setTimeout(loadAlarms, 0); }
  }
}

function alarmMessage(text) {
  const m = document.getElementById("alarms-msg");
  m.textContent = text;
  m.hidden = !text;
}

function showAlarms(body) {
  const sec = document.getElementById("alarms-section");
  sec.hidden = false;
  alarmMessage("");
  const none = body.notifiers.length === 0;
  document.getElementById("alarms-none").hidden = !none;
  sec.dataset.notifiers = body.notifiers.join(",");
  document.getElementById("alarms-notifiers").textContent = none ? "" :
    `journal of ${body.notifiers.join(", ")}`;
  document.getElementById("alarms-count").textContent = none ? "" :
    body.alarms.length < body.total ? `(${body.alarms.length} of ${body.total})` : `(${body.total})`;
  const table = document.getElementById("alarms");
  table.hidden = none;
  table.dataset.total = String(body.total);
  alarms.list = body.alarms;
  const rows = [];
  for (const a of body.alarms) {
    rows.push(alarmRow(a));
    const form = alarms.forms.get(a.id);
    if (form) rows.push(form);
  }
  for (const id of [...alarms.forms.keys()]) {
    if (!body.alarms.some((a) => a.id === id)) alarms.forms.delete(id);
  }
  if (!none && body.alarms.length === 0) {
    const tr = el("tr", { class: "alarm-empty" });
    tr.append(el("td", { colspan: "11" }, body.total ? "No alarm on this page." :
      "No alarm matches: every bearing, sensor and monitor the notifiers watch is normal."));
    rows.push(tr);
  }
  table.tBodies[0].replaceChildren(...rows);
}

function alarmRow(a) {
  const tr = el("tr", { class: `alarm ${a.state}`, "data-alarm": a.id, "data-state": a.state,
    "data-shelved": String(a.shelved) });
  const st = el("td", { class: "astate" });
  st.append(el("span", { class: `pill ${a.state}` }, a.state));
  if (a.shelved) st.append(el("span", { class: "pill shelved" }, "shelved"));
  const who = el("td", { class: "subject" });
  const kind = a.subject_kind === "bearing" ? "bearing" : a.subject_kind;
  who.append(document.createTextNode(`${a.machine} / ${kind} `));
  if (a.bearing) {
    const link = el("a", { href: `#bearing-${a.bearing}`, class: "panel-link",
      title: "the bearing's panel on this page" }, a.bearing);
    link.addEventListener("click", (ev) => { ev.preventDefault(); goToBearing(a.machine, a.bearing); });
    who.append(link);
  } else {
    who.append(el("strong", {}, a.subject));
  }
  if (a.detail) who.append(el("div", { class: "muted" }, a.detail));
  const raised = el("td", { class: "raised" });
  raised.append(document.createTextNode(utc(a.raised)),
    el("div", { class: "muted" }, `window ${utc(a.time)}`));
  const ack = el("td", { class: "acked" });
  if (a.acknowledged_by) {
    ack.append(document.createTextNode(`${a.acknowledged_by}, ${utc(a.acknowledged_at)}`));
    if (a.acknowledge_comment) ack.append(el("div", { class: "comment" }, a.acknowledge_comment));
  }
  const shelf = el("td", { class: "shelf" });
  if (a.shelved_until) {
    shelf.append(document.createTextNode(
      `${a.shelved ? "until" : "was until"} ${utc(a.shelved_until)}, ${a.shelved_by || ""}`));
    if (a.shelve_comment) shelf.append(el("div", { class: "comment" }, a.shelve_comment));
  }
  const links = el("td", { class: "links" });
  if (a.links.health) links.append(el("a", { href: a.links.health, class: "health-link" }, "health"), " ");
  if (a.links.evidence) {
    if (alarms.evidence) {
      const ev = el("a", { href: a.links.evidence, class: "evidence-link" }, "evidence");
      ev.addEventListener("click", async (e) => {
        e.preventDefault();
        await goToBearing(a.machine, a.bearing);
        if (a.machine === state.machine) await showEvidence(a.machine, a.bearing);
      });
      links.append(ev);
    } else {
      links.append(el("span", { class: "evidence-link muted", title: a.links.evidence },
        "evidence (not served yet)"));
    }
  }
  const act = el("td", { class: "actions" });
  if (a.state === "active") act.append(actionButton(a, "ack"));
  if (a.state !== "cleared") act.append(actionButton(a, "shelve"));
  tr.append(st, who, el("td", { class: `sev ${a.severity}` }, a.severity),
    el("td", { class: "cond" }, a.condition), raised,
    el("td", { class: "hi" }, a.health_index === null ? "n/a" : fmt(a.health_index, 2)),
    el("td", { class: "rul" }, alarmRul(a)), ack, shelf, links, act);
  return tr;
}

function actionButton(a, action) {
  const b = el("button", { type: "button", "data-action": action }, ACTIONS[action]);
  b.addEventListener("click", () => openForm(a, action));
  return b;
}

// The form of one command under its alarm's row: who, a comment, for shelving how long. The
// same command's form already open stays as it is (what was typed in it is kept).
function openForm(a, action) {
  const open = alarms.forms.get(a.id);
  if (open && open.dataset.action === action && open.isConnected) {
    open.querySelector("input[name=by]").focus();
    return;
  }
  const tr = el("tr", { class: "alarm-form", "data-form-for": a.id, "data-action": action });
  const td = el("td", { colspan: "11" });
  const form = el("form", {});
  const title = a.bearing ? `${a.machine} / ${a.bearing}` : `${a.machine} / ${a.subject}`;
  form.append(el("strong", {}, `${ACTIONS[action]} ${title} (${a.condition}): `));
  const by = el("input", { name: "by", required: "", maxlength: "200", size: "14",
    placeholder: "your name", autocomplete: "name" });
  by.value = localStorage.getItem("clearmon.by") || "";
  const comment = el("input", { name: "comment", maxlength: "2000", size: "36",
    placeholder: action === "ack" ? "what is being done" : "why" });
  const lab = (text, input) => { const l = el("label", {}, `${text} `); l.append(input); return l; };
  form.append(lab("who", by), lab("comment", comment));
  if (action === "shelve") {
    const sel = el("select", { name: "for" });
    for (const [v, t] of SHELVE_FOR) sel.append(el("option", { value: v }, t));
    sel.value = "28800";
    form.append(lab("for", sel));
  }
  const cancel = el("button", { type: "button", class: "cancel" }, "cancel");
  form.append(el("button", { type: "submit" }, ACTIONS[action]), cancel,
    el("span", { class: "form-msg", role: "alert" }, ""));
  cancel.addEventListener("click", () => { alarms.forms.delete(a.id); tr.remove(); });
  form.addEventListener("submit", (ev) => { ev.preventDefault(); submitForm(a.id, action, form); });
  td.append(form);
  tr.append(td);
  const old = alarms.forms.get(a.id);
  if (old) old.remove();
  alarms.forms.set(a.id, tr);
  const row = document.querySelector(`#alarms tr[data-alarm="${a.id}"]`);
  if (row) row.after(tr);
  by.focus();
}

async function submitForm(id, action, form) {
  const msg = form.querySelector(".form-msg");
  const body = { by: form.elements.by.value.trim(), comment: form.elements.comment.value };
  if (!body.by) { msg.textContent = "Say who you are."; return; }
  if (action === "shelve") {
    body.until = new Date(Date.now() + Number(form.elements.for.value) * 1000).toISOString();
  }
  localStorage.setItem("clearmon.by", body.by);
  msg.textContent = "sending...";
  for (const b of form.querySelectorAll("button")) b.disabled = true;
  let ok = false;
  try {
    const r = await fetch(`/api/alarms/${encodeURIComponent(id)}/${action}`, {
      method: "POST",
      // the page's policy is no-referrer, under which a POST says "Origin: null", which the
      // API refuses (403); same-origin gives the API our own origin and nothing to others
      referrerPolicy: "same-origin",
      headers: { "Content-Type": "application/json", Accept: "application/json" },
      body: JSON.stringify(body),
    });
    if (r.ok) {
      ok = true;
    } else {
      msg.textContent = `${ACTIONS[action]} failed: ${await failure(r)}`;
    }
  } catch (e) {
    msg.textContent = `${ACTIONS[action]} failed: ${e.message}`;
  } finally {
    for (const b of form.querySelectorAll("button")) b.disabled = false;
  }
  if (ok) {
    alarms.forms.get(id)?.remove();
    alarms.forms.delete(id);
  }
  form.closest("tr").dataset.result = ok ? "ok" : "error";
  await loadAlarms();
}

// ---- evidence: the spectra behind a bearing's state, with fault-frequency markers -------------
const FAMILY_LABELS = {
  outer_race: "BPFO", inner_race: "BPFI", rolling_element: "2BSF", cage: "FTF", shaft: "fr",
};
const FAMILY_COLORS = {
  outer_race: "#c62828", inner_race: "#1565c0", rolling_element: "#6a1b9a", cage: "#00838f",
  shaft: "#757575",
};

function sig(v) {
  return v === null || v === undefined ? "n/a" : String(Number(Number(v).toPrecision(6)));
}

function markerLabel(m) {
  return `${FAMILY_LABELS[m.family] || m.family} ${m.order}x`;
}

function evidenceBlock(id) {
  const box = el("section", { class: "evidence", id: `evidence-${id}` });
  const btn = el("button", { type: "button", class: "evidence-btn", id: `evbtn-${id}` },
    "spectra / evidence");
  btn.addEventListener("click", () => {
    if (state.machine) showEvidence(state.machine, id);
  });
  const body = el("div", { class: "evbody", id: `evbody-${id}` });
  body.hidden = true;
  body.append(
    el("p", { class: "evdiag", id: `evdiag-${id}` }, ""),
    el("div", { class: "evplot", id: `evenv-${id}` }),
    el("div", { class: "evplot", id: `evspec-${id}` }),
    el("table", { class: "evtable", id: `evharm-${id}` }),
    el("table", { class: "evtable", id: `evmarkers-${id}` }),
  );
  box.append(btn, body);
  return box;
}

function faultText(f) {
  return f === "none" ? "no fault family" : f.replace("_", " ");
}

async function fetchEvidence(machine, bearing) {
  const url = api(machine, "bearings", bearing, "evidence");
  const r = await fetch(url, { headers: { Accept: "application/json" } });
  if (r.status === 404) return getJSON(`${url}?latest=true`); // none held: of the latest window
  if (!r.ok) {
    let msg = `${r.status}`;
    try { msg = (await r.json()).detail || msg; } catch (_) { /* not JSON */ }
    throw new Error(`${url}: ${msg}`);
  }
  return r.json();
}

function lineShapes(xs, color, dash, yref = "paper") {
  return xs.map((x) => ({
    type: "line", xref: "x", yref, x0: x, x1: x, y0: 0, y1: 1,
    line: { color, width: 1, dash },
  }));
}

function spectrumTrace(sp, name) {
  const x = sp.values.map((_, i) => i * sp.df_hz);
  return { x, y: sp.values, type: "scatter", mode: "lines", name, line: { width: 1, color: "#37474f" } };
}

async function showEvidence(machine, bearing) {
  const body = document.getElementById(`evbody-${bearing}`);
  const diag = document.getElementById(`evdiag-${bearing}`);
  if (!body) return;
  body.hidden = false;
  body.dataset.loaded = "";
  diag.textContent = "Loading the evidence...";
  let e;
  try {
    e = await fetchEvidence(machine, bearing);
  } catch (err) {
    diag.textContent = `No evidence: ${err.message}`;
    body.dataset.loaded = "error";
    return;
  }
  const ev = e.evidence;
  const d = ev.diagnosis;
  const [lo, hi] = d.band_hz;
  const why = e.trigger === "request" ? "asked for" : `state changed to ${e.trigger}`;
  diag.replaceChildren(
    el("strong", {}, `Diagnosis: ${faultText(d.fault)}`),
    document.createTextNode(
      `, confidence ${fmt(d.confidence, 2)} | band ${sig(lo)}-${sig(hi)} Hz` +
      `${d.prewhitened ? " (pre-whitened)" : ""} | window ${utc(e.window_start)}, ` +
      `${sig(e.window_s)} s at ${sig(e.rpm)} rpm, ${e.sensor} (${why})` +
      (d.note ? ` | ${d.note}` : "")),
  );
  diag.dataset.fault = d.fault;
  // harmonics of the answer's family (for none: the best-scoring one), with their SNRs
  const harm = document.getElementById(`evharm-${bearing}`);
  const hh = el("tr", {});
  for (const c of ["family", "line", "order", "predicted Hz", "found Hz", "SNR dB"]) hh.append(el("th", {}, c));
  harm.replaceChildren(hh);
  for (const h of d.harmonics) {
    const tr = el("tr", { "data-order": String(h.order), "data-kind": h.kind, "data-snr": String(h.snr_db) });
    for (const c of [h.family, h.kind.replace("_", " "), h.order, sig(h.predicted_hz),
      sig(h.frequency_hz), fmt(h.snr_db, 3)]) tr.append(el("td", {}, String(c)));
    harm.append(tr);
  }
  // markers: family and harmonic, at the window's speed
  const width = hi - lo;
  const mt = document.getElementById(`evmarkers-${bearing}`);
  const mh = el("tr", {});
  for (const c of ["marker", "family", "order", "Hz"]) mh.append(el("th", {}, c));
  mt.replaceChildren(mh);
  for (const m of ev.markers) {
    const tr = el("tr", { class: "marker", "data-family": m.family, "data-order": String(m.order),
      "data-frequency": String(m.frequency_hz), "data-label": markerLabel(m) });
    for (const c of [markerLabel(m), m.family.replace("_", " "), m.order, sig(m.frequency_hz)]) {
      tr.append(el("td", {}, String(c)));
    }
    mt.append(tr);
  }
  if (hasPlotly()) {
    const shown = ev.markers.filter((m) => m.frequency_hz <= width);
    const envLayout = {
      title: { text: `Squared-envelope spectrum of ${sig(lo)}-${sig(hi)} Hz`, font: { size: 13 } },
      margin: MARGIN, height: 300, showlegend: false,
      xaxis: { title: { text: "Hz", font: { size: 11 } }, range: [0, Math.min(width, 1.2 * Math.max(...shown.map((m) => m.frequency_hz), 1))] },
      yaxis: { title: { text: "unit^2", font: { size: 11 } } },
      shapes: shown.map((m) => lineShapes([m.frequency_hz], FAMILY_COLORS[m.family] || "#000", "dot")[0]),
      annotations: shown.map((m, i) => ({
        x: m.frequency_hz, y: 1 - 0.06 * (i % 5), xref: "x", yref: "paper", text: markerLabel(m),
        showarrow: false, font: { size: 10, color: FAMILY_COLORS[m.family] || "#000" }, textangle: -90,
      })),
    };
    await Plotly.react(`evenv-${bearing}`, [spectrumTrace(ev.envelope_spectrum, "envelope")], envLayout, CONFIG);
    const sb = ev.sidebands;
    const specShapes = [
      ...lineShapes([...new Set(sb.map((p) => p.carrier_hz))], "#2e7d32", "solid"),
      ...sb.flatMap((p) => lineShapes([p.lower_hz, p.upper_hz], p.excluded ? "#bdbdbd" : "#ef8f00", "dash")),
    ];
    if (ev.carrier_band_hz) {
      specShapes.push({ type: "rect", xref: "x", yref: "paper", x0: ev.carrier_band_hz[0],
        x1: ev.carrier_band_hz[1], y0: 0, y1: 1, fillcolor: "#2e7d32", opacity: 0.08, line: { width: 0 } });
    }
    const specLayout = {
      title: { text: "Amplitude spectrum: MSB-SE carriers (green) and sidebands fc -+ h BPFO (orange; grey: left out)", font: { size: 13 } },
      margin: MARGIN, height: 300, showlegend: false,
      xaxis: { title: { text: "Hz", font: { size: 11 } } },
      yaxis: { title: { text: "unit", font: { size: 11 } }, type: "log" },
      shapes: specShapes,
    };
    await Plotly.react(`evspec-${bearing}`, [spectrumTrace(ev.spectrum, "spectrum")], specLayout, CONFIG);
  }
  body.dataset.loaded = "1";
  body.dataset.window = e.window_start;
}

async function goToBearing(machine, bearing) {
  if (machine !== state.machine && state.names && state.names.split(",").includes(machine)) {
    await selectMachine(machine);
  }
  const card = document.getElementById(`bearing-${bearing}`);
  if (!card || machine !== state.machine) {
    alarmMessage(`No panel of ${machine} / ${bearing} on this page (no monitor of it answers).`);
    return;
  }
  card.hidden = false;
  card.scrollIntoView({ block: "start" });
  card.classList.add("flash");
  setTimeout(() => card.classList.remove("flash"), 2000);
}

function startAlarms() {
  for (const id of ["alarm-state", "alarm-since"]) {
    document.getElementById(id).addEventListener("change", loadAlarms);
  }
  setInterval(() => { if (!document.hidden) loadAlarms(); }, ALARM_POLL_MS);
  document.addEventListener("visibilitychange", () => { if (!document.hidden) loadAlarms(); });
  return loadAlarms();
}

window.addEventListener("load", async () => {
  if (!hasPlotly()) notice("The chart library is not installed (pip install plotly).");
  document.getElementById("range").addEventListener("change", (ev) => {
    state.range = ev.target.value;
    applyRange(false);
  });
  // choosing the shown range again fires no change: the zooms are reset here
  document.getElementById("reset-zoom").addEventListener("click", () => applyRange(false));
  for (const box of document.querySelectorAll("#state-filter input")) {
    box.addEventListener("change", applyFilter);
  }
  for (const radio of document.querySelectorAll("#method-switch input")) {
    radio.addEventListener("change", async (ev) => {
      state.method = ev.target.value;
      if (state.machine) await loadComparison(state.machine);
    });
  }
  await Promise.all([loadMachines(), startAlarms()]);
  setInterval(loadMachines, REFRESH_MS * 4);
  setInterval(() => state.machine && loadHealth(state.machine), REFRESH_MS);
  document.body.dataset.ready = "1";
});
