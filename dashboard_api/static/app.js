// clearmon dashboard: machines and bearings with their health (state, health index with its
// thresholds and onset, remaining useful life with its band, as the monitors computed them),
// trend plots of MSB-SE beside envelope BPFO, RMS and kurtosis with their monotonicity, the
// Table 11 comparison, and live updates from the API's Server-Sent Events. No build step, no
// external resources.
"use strict";

const INDICATORS = [
  ["msb_se", "MSB-SE"],
  ["bpfo_envelope", "Envelope at BPFO"],
  ["rms", "RMS"],
  ["kurtosis", "Kurtosis"],
];
const HEALTH_SERIES = ["health_index", "rul_s", "rul_low_s", "rul_high_s"];
const PAGE = 5000;
const MAX_PAGES = 20;
const REFRESH_MS = 15000;

const state = {
  machine: null,
  detail: null,
  source: null,
  comparison: null,
  pending: false,
  names: null,
  health: {},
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
  if (v === null || v === undefined) return "n/a";
  const a = Math.abs(v);
  return a !== 0 && (a < 1e-2 || a >= 1e4) ? v.toExponential(2) : v.toFixed(digits);
}

function duration(s) {
  if (s === null || s === undefined) return "n/a";
  if (s < 120) return `${s.toFixed(0)} s`;
  if (s < 7200) return `${(s / 60).toFixed(1)} min`;
  if (s < 172800) return `${(s / 3600).toFixed(1)} h`;
  return `${(s / 86400).toFixed(1)} d`;
}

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
    return;
  }
  state.names = names;
  nav.replaceChildren();
  if (machines.length === 0) {
    nav.append(el("p", { class: "muted" }, "No monitor answers yet."));
    return;
  }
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
  const head = document.getElementById("machine-head");
  head.replaceChildren(
    el("h2", {}, `${detail.machine}`),
    el("p", { class: "muted" },
      `${detail.description} | speed ${fmt(detail.speed_rpm, 1)} rpm (${detail.speed_source})`),
  );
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
  connectEvents(machine);
  stamp();
}

function bearingCard(b) {
  const card = el("article", { class: "bearing", id: `bearing-${b.id}` });
  const h = el("h2", {});
  h.append(el("span", {}, `Bearing ${b.id}`), badge("learning"));
  h.lastChild.id = `state-${b.id}`;
  const f = b.frequencies;
  const facts = el("p", { class: "facts" },
    `${b.designation || ""} on shaft ${b.shaft} | BPFO ${fmt(f.bpfo_hz, 2)} Hz, ` +
    `BPFI ${fmt(f.bpfi_hz, 2)} Hz, BSF ${fmt(f.bsf_hz, 2)} Hz, FTF ${fmt(f.ftf_hz, 2)} Hz`);
  const change = el("p", { class: "facts", id: `change-${b.id}` }, "");
  const panel = el("div", { class: "health", id: `health-${b.id}` });
  panel.append(
    el("p", { class: "summary", id: `hsum-${b.id}` }, "Health: waiting for the monitor"),
    el("div", { class: "hplots" }),
  );
  panel.lastChild.append(
    el("div", { class: "hplot", id: `hi-${b.id}` }),
    el("div", { class: "hplot", id: `rul-${b.id}` }),
  );
  const plots = el("div", { class: "plots" });
  for (const [ind] of INDICATORS) plots.append(el("div", { class: "plot", id: `plot-${b.id}-${ind}` }));
  card.append(h, facts, panel, change, plots);
  return card;
}

async function fetchTrend(machine, bearing, indicator) {
  const x = [];
  const y = [];
  let cursor = null;
  for (let i = 0; i < MAX_PAGES; i++) {
    const q = new URLSearchParams({ indicator, limit: String(PAGE) });
    if (cursor) q.set("cursor", cursor);
    const page = await getJSON(`${api(machine, "bearings", bearing, "trend")}?${q}`);
    for (const p of page.points) { x.push(p.time); y.push(p.value); }
    cursor = page.next;
    if (!cursor) break;
  }
  return { x, y };
}

async function loadBearing(machine, bearing) {
  await Promise.all(INDICATORS.map(async ([ind, label]) => {
    const div = document.getElementById(`plot-${bearing}-${ind}`);
    let data;
    try {
      data = await fetchTrend(machine, bearing, ind);
    } catch (e) {
      div.textContent = e.message;
      return;
    }
    if (typeof Plotly === "undefined") {
      div.textContent = `${label}: ${data.y.length} points (chart library unavailable)`;
      return;
    }
    const layout = {
      title: { text: label, font: { size: 13 } },
      margin: { l: 55, r: 10, t: 30, b: 35 },
      xaxis: { type: "date" },
      yaxis: { exponentformat: "e" },
      showlegend: false,
    };
    await Plotly.newPlot(div, [{ x: data.x, y: data.y, mode: "lines", name: ind }], layout,
      { displaylogo: false, responsive: true });
    div.dataset.points = String(data.y.length);
  }));
}

// ---- Table 11 and health -------------------------------------------------------------------
async function loadComparison(machine) {
  let cmp;
  try {
    cmp = await getJSON(`${api(machine, "monotonicity")}?method=sign`);
  } catch (e) {
    notice(e.message);
    return;
  }
  state.comparison = cmp;
  const table = document.getElementById("comparison");
  const head = el("tr", {});
  head.append(el("th", {}, "bearing"));
  for (const ind of cmp.indicators) {
    head.append(el("th", {}, (INDICATORS.find((x) => x[0] === ind) || [ind, ind])[1]));
  }
  const rows = [head];
  for (const row of cmp.rows) {
    const tr = el("tr", { "data-bearing": row.bearing });
    tr.append(el("td", {}, row.bearing));
    const vals = cmp.indicators.map((i) => row.cells[i] ? row.cells[i].value : null);
    const best = Math.max(...vals.map((v) => (v === null ? -1 : v)));
    cmp.indicators.forEach((ind, j) => {
      const c = row.cells[ind];
      const td = el("td", { title: c ? `${c.n} points` : "" }, fmt(vals[j], 3));
      if (vals[j] !== null && vals[j] === best) td.classList.add("best");
      tr.append(td);
      updateTitle(row.bearing, ind, vals[j]);
    });
    rows.push(tr);
  }
  table.replaceChildren(...rows);
  document.getElementById("comparison-section").hidden = false;
}

function updateTitle(bearing, ind, value) {
  const div = document.getElementById(`plot-${bearing}-${ind}`);
  if (!div || typeof Plotly === "undefined" || !div.data) return;
  const label = (INDICATORS.find((x) => x[0] === ind) || [ind, ind])[1];
  Plotly.relayout(div, { "title.text": `${label}  (monotonicity ${fmt(value, 2)})` });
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
    const parts = [`Health index ${fmt(h.health_index, 2)} (watch ${t.watch}, alarm ${t.alarm}, ` +
      `failure ${t.failure_health_index})`];
    if (h.state === "learning") {
      parts.push(h.note || `learning the baseline: ${h.baseline_windows}/${t.baseline_windows} windows`);
    }
    if (h.onset_time) parts.push(`onset ${new Date(h.onset_time).toLocaleString()}`);
    if (h.rul_s !== null) {
      parts.push(`RUL ${duration(h.rul_s)} (10-90 %: ${duration(h.rul_low_s)} - ` +
        `${duration(h.rul_high_s)}, ${h.rul_source})`);
    }
    const faults = Object.entries(h.sensor_faults).map(([s, f]) => `${s} ${f}`);
    if (faults.length) parts.push(`sensor faults: ${faults.join(", ")}`);
    const sum = document.getElementById(`hsum-${b.id}`);
    sum.textContent = parts.join(" | ");
    sum.dataset.state = h.state;
    let text = h.indicators.map((i) =>
      `${i.indicator} ${i.deviation === null ? "n/a" : fmt(i.deviation, 2)}` +
      (i.state ? ` (${i.state})` : "")).join(", ");
    text = text ? `Deviation from baseline (robust-scale units): ${text}` : "";
    if (h.iso10816) text += `${text ? " | " : ""}ISO 10816-3 zone ${h.iso10816.zone}`;
    document.getElementById(`change-${b.id}`).textContent = text;
    markHealth(b.id, h);
  }));
}

function showState(machine, bearing, s) {
  const el0 = document.getElementById(`state-${bearing}`);
  if (el0) el0.replaceWith(Object.assign(badge(s), { id: `state-${bearing}` }));
  const li = document.getElementById(`nav-${machine}-${bearing}`);
  if (li) li.replaceChildren(el("span", {}, `${bearing} `), badge(s));
}

// The thresholds as horizontal lines and the onset as a vertical line on the health index plot.
function healthShapes(h) {
  const line = (y, color) => ({ type: "line", xref: "paper", x0: 0, x1: 1, y0: y, y1: y,
    line: { color, width: 1, dash: "dash" } });
  const shapes = [line(h.thresholds.watch, "#ef8f00"), line(h.thresholds.alarm, "#c62828")];
  if (h.onset_time) {
    shapes.push({ type: "line", yref: "paper", y0: 0, y1: 1, x0: h.onset_time, x1: h.onset_time,
      line: { color: "#6a1b9a", width: 2 }, name: "onset" });
  }
  return shapes;
}

function markHealth(bearing, h) {
  const div = document.getElementById(`hi-${bearing}`);
  if (!div || typeof Plotly === "undefined" || !div.data) return;
  Plotly.relayout(div, { shapes: healthShapes(h) });
  div.dataset.onset = h.onset_time || "";
}

async function loadHealthTrend(machine, bearing) {
  const hi = document.getElementById(`hi-${bearing}`);
  const rul = document.getElementById(`rul-${bearing}`);
  let data;
  try {
    data = await Promise.all(HEALTH_SERIES.map((s) => fetchTrend(machine, bearing, s)));
  } catch (e) {
    hi.textContent = e.message;
    return;
  }
  const [idx, med, low, high] = data;
  if (typeof Plotly === "undefined") {
    hi.textContent = `health index: ${idx.y.length} points (chart library unavailable)`;
    return;
  }
  const h = state.health[bearing];
  const margin = { l: 55, r: 10, t: 30, b: 35 };
  await Plotly.newPlot(hi, [{ x: idx.x, y: idx.y, mode: "lines", name: "health index" }], {
    title: { text: "Health index (watch, alarm; onset)", font: { size: 13 } },
    margin, xaxis: { type: "date" }, showlegend: false, shapes: h ? healthShapes(h) : [],
  }, { displaylogo: false, responsive: true });
  hi.dataset.points = String(idx.y.length);
  hi.dataset.onset = h && h.onset_time ? h.onset_time : "";
  const hours = (ys) => ys.map((v) => (v === null ? null : v / 3600));
  await Plotly.newPlot(rul, [
    { x: low.x, y: hours(low.y), mode: "lines", line: { width: 0 }, name: "10 %" },
    { x: high.x, y: hours(high.y), mode: "lines", line: { width: 0 }, fill: "tonexty",
      fillcolor: "rgba(33, 150, 243, 0.2)", name: "90 %" },
    { x: med.x, y: hours(med.y), mode: "lines", line: { color: "#1565c0" }, name: "median" },
  ], {
    title: { text: "Remaining useful life (h), median and 10-90 % band", font: { size: 13 } },
    margin, xaxis: { type: "date" }, showlegend: false,
  }, { displaylogo: false, responsive: true });
  rul.dataset.points = String(med.y.length);
}

function extendHealth(rec) {
  const h = rec.health;
  if (!h || typeof Plotly === "undefined") return;
  const hi = document.getElementById(`hi-${rec.bearing}`);
  if (!hi || !hi.data) return;
  const n = hi.data[0].x.length;
  if (n && hi.data[0].x[n - 1] === rec.time) return; // the other sensor's record of the window
  Plotly.extendTraces(hi, { x: [[rec.time]], y: [[h.health_index]] }, [0]);
  hi.dataset.points = String(hi.data[0].x.length);
  const rul = document.getElementById(`rul-${rec.bearing}`);
  if (!rul || !rul.data) return;
  const hours = (v) => (v === null || v === undefined ? null : v / 3600);
  Plotly.extendTraces(rul, {
    x: [[rec.time], [rec.time], [rec.time]],
    y: [[hours(h.rul_low_s)], [hours(h.rul_high_s)], [hours(h.rul_s)]],
  }, [0, 1, 2]);
  rul.dataset.points = String(rul.data[2].x.length);
}

// ---- live updates --------------------------------------------------------------------------
function connectEvents(machine) {
  if (state.source) state.source.close();
  const live = document.getElementById("live");
  const src = new EventSource(api(machine, "events"));
  state.source = src;
  src.onopen = () => { live.textContent = "live"; live.className = "live on"; };
  src.onerror = () => { live.textContent = "reconnecting"; live.className = "live off"; };
  src.addEventListener("indicators", (ev) => {
    const rec = JSON.parse(ev.data);
    if (rec.machine !== state.machine || typeof Plotly === "undefined") return;
    for (const [ind] of INDICATORS) {
      const div = document.getElementById(`plot-${rec.bearing}-${ind}`);
      if (!div || !div.data) continue;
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
    stamp();
  });
}

function scheduleRefresh() {
  if (state.pending) return;
  state.pending = true;
  setTimeout(async () => {
    state.pending = false;
    if (state.machine) await Promise.all([loadHealth(state.machine), loadComparison(state.machine)]);
  }, 2000);
}

function stamp() {
  document.getElementById("updated").textContent = `updated ${new Date().toLocaleTimeString()}`;
}

window.addEventListener("load", async () => {
  if (typeof Plotly === "undefined") notice("The chart library is not installed (pip install plotly).");
  await loadMachines();
  setInterval(loadMachines, REFRESH_MS * 4);
  setInterval(() => state.machine && loadHealth(state.machine), REFRESH_MS);
  document.body.dataset.ready = "1";
});
