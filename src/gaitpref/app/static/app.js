// The page: describe -> rank (drag or keyboard, ties) -> learn -> refine / save. Uses only the
// JSON API. The session id lives in the URL (#session=ID) so a reload restores it.
import { play, loadModel, renderMode, setPaused } from "/static/viewer.js";

const $ = sel => document.querySelector(sel);
const state = { session: null, round: 0, candidates: [], order: [], tie: new Set(), result: null, busy: false };

// ---- helpers -------------------------------------------------------------------------------
async function api(method, url, body) {
  const opts = { method, headers: {} };
  if (body !== undefined) { opts.headers["Content-Type"] = "application/json"; opts.body = JSON.stringify(body); }
  let resp;
  try { resp = await fetch(url, opts); } catch (e) { throw new Error(`the server did not answer (${e.message})`); }
  let data = null;
  try { data = await resp.json(); } catch { /* not JSON */ }
  if (!resp.ok) throw new Error((data && data.error) || `HTTP ${resp.status}`);
  return data;
}

function showError(msg) {
  const el = $("#error");
  el.textContent = msg || ""; el.hidden = !msg;
}

let progressTimer = null;
function progress(text, fraction) {
  const box = $("#progress"), bar = $("#progress-bar");
  if (text === null) {
    box.hidden = true; clearInterval(progressTimer); progressTimer = null;
    document.body.removeAttribute("aria-busy");
    return;
  }
  box.hidden = false;
  document.body.setAttribute("aria-busy", "true");
  if (fraction === undefined) bar.removeAttribute("value"); else bar.value = Math.round(fraction * 100);
  const started = progressTimer ? box.dataset.started : performance.now();
  box.dataset.started = started;
  const paint = () => { $("#progress-text").textContent = `${text} (${((performance.now() - started) / 1000).toFixed(1)} s)`; };
  paint();
  clearInterval(progressTimer);
  progressTimer = setInterval(paint, 100);
}

function setBusy(busy) {
  state.busy = busy;
  for (const id of ["#propose", "#learn", "#refine", "#save"]) $(id).disabled = busy;
}

async function busyDo(fn) {
  if (state.busy) return;
  setBusy(true); showError("");
  try { await fn(); } catch (e) { showError(e.message); } finally { progress(null); setBusy(false); setPaused(false); }
}

const GAIT_WORDS = { trot: "trot", pace: "pace", bound: "bound" };

function measuredText(s) {
  if (!s) return "";
  const deg = (s.mean_pitch * 180 / Math.PI).toFixed(0);
  let t = `measured ${s.mean_velocity.toFixed(2)} m/s, pitch ${deg}°, ${GAIT_WORDS[s.gait] || s.gait} match ${(100 * s.gait_match[s.gait]).toFixed(0)}%`;
  return t;
}

// ---- ranking state ---------------------------------------------------------------------------
function groups() {
  const out = [];
  state.order.forEach((id, i) => {
    if (i > 0 && state.tie.has(id)) out[out.length - 1].push(id); else out.push([id]);
  });
  return out;
}

function gaitOf(omega) {
  const w = omega.slice(2), names = ["trotting", "pacing", "bounding"];
  return names[w.indexOf(Math.max(...w))];
}

function labelOf(id) { return state.candidates.find(c => c.id === id).label; }

function rankingText() {
  return groups().map(g => g.map(labelOf).join(" = ")).join("  >  ");
}

function announce(msg) { $("#announce").textContent = msg; }

function move(id, delta) {
  const i = state.order.indexOf(id), j = i + delta;
  if (j < 0 || j >= state.order.length) return;
  state.order.splice(i, 1);
  state.order.splice(j, 0, id);
  if (state.order[0] && state.tie.has(state.order[0])) state.tie.delete(state.order[0]);
  layoutCards();
  document.querySelector(`.card[data-id="${id}"]`).focus();
  announce(`${labelOf(id)} moved to place ${j + 1} of ${state.order.length}. Ranking: ${rankingText()}`);
}

function toggleTie(id, on) {
  if (state.order.indexOf(id) === 0) on = false;
  if (on === undefined) on = !state.tie.has(id);
  if (on) state.tie.add(id); else state.tie.delete(id);
  layoutCards();
  announce(`${labelOf(id)} ${on ? "ties with the one before it" : "no longer tied"}. Ranking: ${rankingText()}`);
}

// ---- candidate cards ---------------------------------------------------------------------------
function buildCard(c) {
  const li = document.createElement("li");
  li.className = "card"; li.tabIndex = 0; li.draggable = true; li.dataset.id = c.id;
  li.setAttribute("aria-roledescription", "rankable candidate");
  li.innerHTML = `
    <div class="card-head"><span class="rank"></span><span class="label">${c.label}</span>
      <span class="hint">${gaitOf(c.omega)}</span></div>
    <canvas class="viewer" width="300" height="200" aria-label="Candidate ${c.label} playing"></canvas>
    <p class="words"></p><p class="measured"></p>
    <div class="card-controls">
      <button type="button" class="up" aria-label="Move ${c.label} up (better)">◀</button>
      <label class="tie-toggle"><input type="checkbox" class="tie"> tie with previous</label>
      <button type="button" class="down" aria-label="Move ${c.label} down (worse)">▶</button>
    </div>`;
  li.querySelector(".words").textContent = c.omega_words;
  li.querySelector(".measured").innerHTML = measuredText(c.summary) +
    (c.summary && c.summary.fell ? ' · <span class="warn">fell</span>' : "");
  li.title = c.rationale || "";
  li.querySelector(".up").addEventListener("click", () => move(c.id, -1));
  li.querySelector(".down").addEventListener("click", () => move(c.id, +1));
  li.querySelector(".tie").addEventListener("change", e => toggleTie(c.id, e.target.checked));
  li.addEventListener("keydown", e => {
    if (e.target !== li) return;
    if (e.key === "ArrowLeft" || e.key === "ArrowUp") { e.preventDefault(); move(c.id, -1); }
    else if (e.key === "ArrowRight" || e.key === "ArrowDown") { e.preventDefault(); move(c.id, +1); }
    else if (e.key === "t" || e.key === "T" || e.key === "=") { e.preventDefault(); toggleTie(c.id); }
  });
  li.addEventListener("dragstart", e => {
    e.dataTransfer.setData("text/plain", c.id); e.dataTransfer.effectAllowed = "move";
    li.classList.add("dragging");
  });
  li.addEventListener("dragend", () => { li.classList.remove("dragging"); clearDrop(); });
  li.addEventListener("dragover", e => {
    e.preventDefault(); e.dataTransfer.dropEffect = "move";
    const r = li.getBoundingClientRect(), after = e.clientX > r.left + r.width / 2;
    clearDrop(); li.classList.add(after ? "drop-after" : "drop-before");
  });
  li.addEventListener("dragleave", () => li.classList.remove("drop-before", "drop-after"));
  li.addEventListener("drop", e => {
    e.preventDefault();
    const dragged = e.dataTransfer.getData("text/plain");
    const r = li.getBoundingClientRect(), after = e.clientX > r.left + r.width / 2;
    clearDrop();
    if (!dragged || dragged === c.id || !state.order.includes(dragged)) return;
    state.order.splice(state.order.indexOf(dragged), 1);
    let j = state.order.indexOf(c.id) + (after ? 1 : 0);
    state.order.splice(j, 0, dragged);
    if (state.tie.has(state.order[0])) state.tie.delete(state.order[0]);
    layoutCards();
    announce(`${labelOf(dragged)} moved to place ${j + 1}. Ranking: ${rankingText()}`);
  });
  return li;
}

function clearDrop() {
  document.querySelectorAll(".drop-before, .drop-after").forEach(el => el.classList.remove("drop-before", "drop-after"));
}

function layoutCards() {
  const ol = $("#cards");
  let place = 0;
  state.order.forEach((id, i) => {
    const li = ol.querySelector(`.card[data-id="${id}"]`);
    const tied = i > 0 && state.tie.has(id);
    if (!tied) place = i + 1;
    li.querySelector(".rank").textContent = tied ? `= ${place}` : `#${place}`;
    li.classList.toggle("tied", tied);
    const box = li.querySelector(".tie");
    box.checked = tied; box.disabled = i === 0;
    li.querySelector(".up").disabled = i === 0;
    li.querySelector(".down").disabled = i === state.order.length - 1;
    li.setAttribute("aria-label", `Candidate ${labelOf(id)}, place ${place}${tied ? ", tied" : ""}: ${state.candidates.find(c => c.id === id).omega_words}`);
    ol.appendChild(li); // DOM order = ranking order
  });
  $("#ranking-text").textContent = `Ranking: ${rankingText()}`;
}

async function showRound(data, ranking) {
  state.session = data.session_id; state.round = data.round; state.candidates = data.candidates;
  state.order = data.candidates.map(c => c.id); state.tie = new Set();
  if (ranking) {
    state.order = ranking.flat();
    ranking.forEach(g => g.slice(1).forEach(id => state.tie.add(id)));
  }
  location.hash = `session=${state.session}`;
  $("#description").value = data.description || $("#description").value;
  $("#round-label").textContent = `round ${data.round}`;
  const ol = $("#cards");
  ol.innerHTML = "";
  for (const c of data.candidates) ol.appendChild(buildCard(c));
  layoutCards();
  $("#rank").hidden = false;
  // Fetch every candidate's playback data before calling the round ready.
  let done = 0;
  progress(`Loading playback 0 / ${data.candidates.length}`, 0);
  await Promise.all(data.candidates.map(async c => {
    await play(ol.querySelector(`.card[data-id="${c.id}"] canvas`), c.video_url);
    done += 1;
    progress(`Loading playback ${done} / ${data.candidates.length}`, done / data.candidates.length);
  }));
  ol.dataset.ready = String(data.round);
  document.body.dataset.mode = await renderMode();
}

// ---- learned behaviour ---------------------------------------------------------------------------
function uncertaintyRows(r) {
  const u = r.uncertainty || {}, dl = $("#learned-uncertainty");
  dl.innerHTML = "";
  const add = (name, value, frac) => {
    const dt = document.createElement("dt"); dt.textContent = name;
    const dd = document.createElement("dd");
    const bar = document.createElement("span"); bar.className = "bar";
    const fill = document.createElement("i"); fill.style.width = `${Math.round(100 * Math.min(1, Math.max(0.02, frac)))}%`;
    bar.appendChild(fill); bar.title = "wider bar = less certain";
    const txt = document.createElement("span"); txt.textContent = value;
    dd.append(bar, txt); dl.append(dt, dd);
  };
  const fmt = (x, unit, k = 1, d = 2) => (x === null || x === undefined) ? "not pinned down" : `± ${(x * k).toFixed(d)} ${unit}`;
  add("speed", `${r.omega[0].toFixed(2)} m/s ${fmt(u.velocity, "m/s")}`, u.velocity == null ? 1 : u.velocity / 0.5);
  add("head", `${(r.omega[1] * 180 / Math.PI).toFixed(0)}° ${fmt(u.pitch, "°", 180 / Math.PI, 0)}`, u.pitch == null ? 1 : u.pitch / 0.3);
  const w = r.omega.slice(2), gaits = ["trot", "pace", "bound"];
  const sorted = [...w].sort((a, b) => b - a);
  add("gait", `${gaits[w.indexOf(sorted[0])]} (weights ${gaits.map((g, i) => `${g} ${w[i].toFixed(2)}`).join(", ")})`,
    1 - Math.min(1, sorted[0] - sorted[1]));
}

async function showResult(r) {
  state.result = r;
  $("#learned").hidden = false;
  $("#learned-words").textContent = `It learned: ${r.omega_words}.`;
  uncertaintyRows(r);
  const acc = r.accuracy === null || r.accuracy === undefined ? "n/a" : `${Math.round(100 * r.accuracy)}%`;
  $("#learned-fit").textContent = `Fit to round ${r.round}'s ranking: pairwise agreement ${acc}, loss ${r.loss.toFixed(3)}. ` +
    `${measuredText(r.summary).replace(/^measured/, "Measured")}${r.summary.fell ? " (fell)" : ""}.`;
  $("#learned-mp4").href = r.mp4_url;
  const status = $("#learned-status");
  status.dataset.state = "loading"; status.textContent = "Loading the learned behaviour…";
  await play($("#learned-canvas"), r.video_url, {
    onFrame: (f, n) => {
      status.textContent = `Playing the learned behaviour (round ${r.round}), frame ${f + 1} / ${n}`;
    },
  });
  status.dataset.state = "playing";
  status.textContent = `Playing the learned behaviour (round ${r.round})`;
}

// ---- library -------------------------------------------------------------------------------------
async function refreshLibrary() {
  const data = await api("GET", "/api/behaviours");
  const ul = $("#behaviours");
  ul.innerHTML = "";
  if (!data.behaviours.length) { ul.innerHTML = '<li class="hint">Nothing saved yet.</li>'; return; }
  for (const b of data.behaviours) {
    const li = document.createElement("li"); li.className = "item"; li.dataset.id = b.id;
    const name = document.createElement("span"); name.className = "name"; name.textContent = b.name;
    const playBtn = document.createElement("button"); playBtn.type = "button"; playBtn.textContent = "Play";
    playBtn.setAttribute("aria-label", `Play ${b.name}`);
    playBtn.addEventListener("click", async () => {
      $("#library-viewer").hidden = false;
      $("#library-status").textContent = `${b.name}: ${b.omega_words}`;
      await play($("#library-canvas"), b.video_url);
    });
    const exp = document.createElement("a"); exp.href = b.export_url; exp.textContent = "Export JSON";
    exp.setAttribute("download", `${b.name}.json`);
    const mp4 = document.createElement("a"); mp4.href = b.mp4_url; mp4.textContent = "MP4"; mp4.target = "_blank";
    const meta = document.createElement("span"); meta.className = "meta";
    meta.textContent = `"${b.description}" → ${b.omega_words}`;
    li.append(name, playBtn, exp, mp4, meta);
    ul.appendChild(li);
  }
}

// ---- actions -------------------------------------------------------------------------------------
async function propose(ev) {
  ev.preventDefault();
  const description = $("#description").value.trim();
  const n = Number($("#n").value);
  if (!description) { showError("Say what behaviour you want first."); return; }
  await busyDo(async () => {
    $("#learned").hidden = true; state.result = null;
    progress(`Proposing and simulating ${n} candidates`);
    setPaused(true);
    const data = await api("POST", "/api/sessions", { description, n });
    setPaused(false);
    await showRound(data, null);
    document.querySelector("#cards .card").focus();
  });
}

async function learn() {
  await busyDo(async () => {
    progress("Learning from your ranking and simulating the result");
    setPaused(true);
    const r = await api("POST", `/api/sessions/${state.session}/ranking`, { order: groups() });
    setPaused(false);
    await showResult(r);
    $("#learned").scrollIntoView({ behavior: "smooth", block: "nearest" });
  });
}

async function refine() {
  await busyDo(async () => {
    progress("Simulating candidates around what was learned");
    setPaused(true);
    const data = await api("POST", `/api/sessions/${state.session}/refine`, {});
    setPaused(false);
    await showRound(data, null);
    $("#rank").scrollIntoView({ behavior: "smooth", block: "start" });
  });
}

async function save(ev) {
  ev.preventDefault();
  const name = $("#save-name").value.trim();
  if (!name) { showError("Give the behaviour a name."); return; }
  await busyDo(async () => {
    await api("POST", "/api/behaviours", { name, session_id: state.session });
    $("#save-name").value = "";
    await refreshLibrary();
  });
}

async function restore() {
  const m = /session=([0-9a-f]+)/.exec(location.hash) || /[?&]session=([0-9a-f]+)/.exec(location.search);
  if (!m) return;
  await busyDo(async () => {
    progress("Restoring your session");
    const h = await api("GET", `/api/sessions/${m[1]}`);
    const last = h.rounds[h.rounds.length - 1];
    await showRound({ session_id: h.session_id, round: last.round, description: h.description,
      candidates: last.candidates }, last.ranking);
    if (h.result) await showResult(h.result);
  });
}

function init() {
  $("#describe-form").addEventListener("submit", propose);
  $("#learn").addEventListener("click", learn);
  $("#refine").addEventListener("click", refine);
  $("#save-form").addEventListener("submit", save);
  const desc = $("#description");
  desc.addEventListener("input", () => { $("#char-count").textContent = `${desc.value.length} / 500`; });
  desc.addEventListener("keydown", e => {
    if (e.key === "Enter" && !e.shiftKey) { e.preventDefault(); $("#describe-form").requestSubmit(); }
  });
  loadModel().catch(e => showError(e.message));
  refreshLibrary().catch(e => showError(e.message));
  restore();
  document.body.dataset.app = "ready";
}

init();
