// clearmon dashboard: machines and bearings with their health, trend plots of MSB-SE beside
// envelope BPFO, RMS and kurtosis with their monotonicity, the Table 11 comparison, and live
// updates from the API's Server-Sent Events. No build step, no external resources.
"use strict";

const INDICATORS = [
  ["msb_se", "MSB-SE"],
  ["bpfo_envelope", "Envelope at BPFO"],
  ["rms", "RMS"],
  ["kurtosis", "Kurtosis"],
];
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
      li.append(el("span", {}, `${b.id} `), badge("unknown"));
      li.addEventListener("click", () =>
        document.getElementById(`bearing-${b.id}`).scrollIntoView({ behavior: "smooth" }));
      ul.append(li);
    }
    box.append(bearingCard(b));
  }
  await Promise.all(detail.bearings.map((b) => loadBearing(machine, b.id)));
  await Promise.all([loadComparison(machine), loadHealth(machine)]);
  connectEvents(machine);
  stamp();
}

function bearingCard(b) {
  const card = el("article", { class: "bearing", id: `bearing-${b.id}` });
  const h = el("h2", {});
  h.append(el("span", {}, `Bearing ${b.id}`), badge("unknown"));
  h.lastChild.id = `state-${b.id}`;
  const f = b.frequencies;
  const facts = el("p", { class: "facts" },
    `${b.designation || ""} on shaft ${b.shaft} | BPFO ${fmt(f.bpfo_hz, 2)} Hz, ` +
    `BPFI ${fmt(f.bpfi_hz, 2)} Hz, BSF ${fmt(f.bsf_hz, 2)} Hz, FTF ${fmt(f.ftf_hz, 2)} Hz`);
  const change = el("p", { class: "facts", id: `change-${b.id}` }, "");
  const plots = el("div", { class: "plots" });
  for (const [ind] of INDICATORS) plots.append(el("div", { class: "plot", id: `plot-${b.id}-${ind}` }));
  card.append(h, facts, change, plots);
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
    const s = document.getElementById(`state-${b.id}`);
    if (s) s.replaceWith(Object.assign(badge(h.state), { id: `state-${b.id}` }));
    const li = document.getElementById(`nav-${machine}-${b.id}`);
    if (li) li.replaceChildren(el("span", {}, `${b.id} `), badge(h.state));
    const parts = h.indicators.map((i) =>
      `${i.indicator} ${i.change_pct === null ? "n/a" : (i.change_pct >= 0 ? "+" : "") +
        i.change_pct.toFixed(0) + " %"} (${i.state})`);
    let text = `Change from baseline (median of first ${h.baseline_windows} windows): ` +
      parts.join(", ");
    if (h.iso10816) text += ` | ISO 10816-3 zone ${h.iso10816.zone}`;
    document.getElementById(`change-${b.id}`).textContent = text;
  }));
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
    stamp();
    scheduleRefresh();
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
