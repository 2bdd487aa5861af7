// The page: describe -> rank (drag or keyboard, ties) -> learn -> refine / save, using only
// the JSON API. The URL says what is on screen (#session=ID&round=N), so Back and Forward walk
// through sessions and rounds and a reload restores them. Requests that simulate are streamed
// (api.js): the cards and the learned behaviour play from the first seconds while the rest is
// still being simulated, and every wait shows what is happening beside the pressed control and
// in the panel that will change.
import { api, stream } from "/static/api.js";
import { play, continueWith, loadModel, renderMode, setWaiting, stop } from "/static/viewer.js";

const $ = sel => document.querySelector(sel);
const $$ = sel => [...document.querySelectorAll(sel)];
const MAX_DESCRIPTION = 500;
const RECENT_KEY = "gaitpref.recent", OWNED_KEY = "gaitpref.owned", RECENT_MAX = 8;

const state = {
  session: null, description: "", history: null, // the session's rounds, as the server has them
  round: 0, latest: 0, candidates: [], order: [], tie: new Set(), touched: false,
  result: null, busy: false, gen: 0, // gen: bumped by each navigation; stale answers are dropped
};

// ---- small helpers -------------------------------------------------------------------------
function el(tag, attrs = {}, ...children) {
  const e = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs)) {
    if (k === "class") e.className = v; else if (k === "text") e.textContent = v;
    else if (k.startsWith("on")) e.addEventListener(k.slice(2), v); else e.setAttribute(k, v);
  }
  e.append(...children);
  return e;
}

function load(key, fallback) {
  try { return JSON.parse(localStorage.getItem(key)) ?? fallback; } catch { return fallback; }
}
function keep(key, value) { try { localStorage.setItem(key, JSON.stringify(value)); } catch { /* private mode */ } }

function showError(sel, msg) { const box = $(sel); box.textContent = capital(msg || ""); box.hidden = !msg; }
function clearErrors(...sels) { for (const s of sels) showError(s, ""); }

function ensureVisible(target) {
  const r = target.getBoundingClientRect();
  if (r.top < 0 || r.bottom > window.innerHeight) target.scrollIntoView({ block: "nearest" });
}

// Scroll as little as needed to show the pressed control's note and as many of `boxes` (in
// order) as fit on the screen with it; the note always.
function keepInView(note, ...boxes) {
  const margin = 8, rects = [note, ...boxes].filter(e => e && !e.hidden).map(e => e.getBoundingClientRect());
  for (let k = rects.length; k >= 1; k--) {
    const top = Math.min(...rects.slice(0, k).map(r => r.top)), bottom = Math.max(...rects.slice(0, k).map(r => r.bottom));
    if (bottom - top > window.innerHeight - 2 * margin) continue;
    if (top < margin) window.scrollBy(0, top - margin);
    else if (bottom > window.innerHeight - margin) window.scrollBy(0, bottom - window.innerHeight + margin);
    return;
  }
  ensureVisible(note);
}

function capital(s) { return s ? s[0].toUpperCase() + s.slice(1) : s; }

// ---- progress: beside the pressed control and in the panel that will change ------------------
function noteParts(note) {
  if (!note.querySelector(".words")) {
    note.removeAttribute("role"); note.removeAttribute("aria-live");
    note.append(el("span", { class: "spinner", "aria-hidden": "true" }),
      el("span", { class: "words", role: "status" }), el("span", { class: "elapsed", "aria-hidden": "true" }));
  }
  return { words: note.querySelector(".words"), elapsed: note.querySelector(".elapsed") };
}

function say(noteSel, text) { // a lasting message in a control's note, no spinner
  const note = $(noteSel), parts = noteParts(note);
  note.classList.remove("busy"); parts.words.textContent = text || ""; parts.elapsed.textContent = "";
}

function startProgress(noteSel, panelSel) {
  const note = $(noteSel), panel = panelSel ? $(panelSel) : null, parts = noteParts(note);
  const t0 = performance.now();
  let text = "", finished = false;
  note.classList.add("busy");
  if (panel) panel.hidden = false;
  const paint = () => {
    const secs = `${((performance.now() - t0) / 1000).toFixed(1)} s`;
    parts.elapsed.textContent = secs;
    if (panel) panel.querySelector(".progress-text").textContent = `${capital(text)}… ${secs}`;
  };
  const timer = setInterval(paint, 200);
  document.body.dataset.busy = "true";
  setWaiting(true);
  return {
    set(t) { text = t; parts.words.textContent = `${capital(t)}…`; paint(); },
    done() {
      if (finished) return;
      finished = true;
      clearInterval(timer); note.classList.remove("busy");
      parts.words.textContent = ""; parts.elapsed.textContent = "";
      if (panel) panel.hidden = true;
      delete document.body.dataset.busy;
      setWaiting(false);
    },
  };
}

function setBusy(busy) {
  state.busy = busy;
  for (const id of ["#propose", "#learn", "#learn-anyway", "#refine", "#save", "#save-new"]) $(id).disabled = busy;
  if (!busy) updateControls();
}

// Run fn(progress) as the page's one request at a time; a failure is shown in errorSel and the
// page goes back to what the server holds (a failed request never hides an earlier result).
async function busyDo({ note, panel, error }, fn) {
  if (state.busy) return;
  setBusy(true);
  clearErrors("#describe-error", "#rank-error", "#learned-error");
  const progress = startProgress(note, panel);
  const gen = state.gen;
  state.changed = false; // set once the request's answer starts replacing what is on screen
  try {
    await fn(progress, gen);
  } catch (e) {
    progress.done();
    if (state.gen === gen) {
      if (state.changed) await showFromUrl({ keepErrors: true }).catch(() => {});
      else updateControls();
      showError(error, e.message);
    }
  } finally {
    progress.done();
    setBusy(false);
  }
}

// ---- ranking state ---------------------------------------------------------------------------
function groups() {
  const out = [];
  state.order.forEach((id, i) => {
    if (i > 0 && state.tie.has(id)) out[out.length - 1].push(id); else out.push([id]);
  });
  return out;
}

const GAIT_ING = ["trotting", "pacing", "bounding"];
function gaitOf(omega) { const w = omega.slice(2); return GAIT_ING[w.indexOf(Math.max(...w))]; }
function candidate(id) { return state.candidates.find(c => c.id === id); }
function labelOf(id) { return candidate(id).label; }
function rankingText() { return groups().map(g => g.map(labelOf).join(" = ")).join("  >  "); }
function announce(msg) { $("#announce").textContent = msg; }
function viewOnly() { return state.round < state.latest; }

function edited() {
  state.touched = true;
  $("#learn-confirm").hidden = true;
  clearErrors("#rank-error");
  layoutCards();
}

function move(id, delta) {
  if (viewOnly()) return;
  const i = state.order.indexOf(id), j = i + delta;
  if (j < 0 || j >= state.order.length) return;
  state.order.splice(i, 1);
  state.order.splice(j, 0, id);
  if (state.tie.has(state.order[0])) state.tie.delete(state.order[0]);
  edited();
  document.querySelector(`.card[data-id="${id}"]`).focus();
  announce(`${labelOf(id)} moved to place ${j + 1} of ${state.order.length}. Ranking: ${rankingText()}`);
}

function toggleTie(id, on) {
  if (viewOnly()) return;
  if (state.order.indexOf(id) === 0) on = false;
  if (on === undefined) on = !state.tie.has(id);
  if (on) state.tie.add(id); else state.tie.delete(id);
  edited();
  announce(`${labelOf(id)} ${on ? "ties with the one before it" : "no longer tied"}. Ranking: ${rankingText()}`);
}

// ---- candidate cards ---------------------------------------------------------------------------
function measuredText(s) {
  if (!s) return "measuring…";
  const deg = (s.mean_pitch * 180 / Math.PI).toFixed(0);
  return `measured ${s.mean_velocity.toFixed(2)} m/s, head ${deg}°, ${s.gait} match ${(100 * s.gait_match[s.gait]).toFixed(0)} %`;
}

function isVertical() { return $("#cards").dataset.axis === "vertical"; }

function buildCard(c) {
  const li = el("li", { class: "card", tabindex: "0", draggable: "true", "data-id": c.id,
    "aria-roledescription": "rankable candidate", "aria-describedby": "rank-help" });
  const head = el("div", { class: "card-head" }, el("span", { class: "rank" }),
    el("span", { class: "label", text: c.label }), el("span", { class: "gait", text: gaitOf(c.omega) }));
  li.append(head);
  if (c.relation) {
    const last = c.relation === "your last result";
    li.append(el("p", { class: `relation${last ? " last" : ""}`, text: capital(c.relation) }));
  }
  li.append(el("canvas", { class: "viewer", width: "300", height: "200", role: "img",
    "aria-label": `Candidate ${c.label} playing` }));
  li.append(el("p", { class: "words", text: c.omega_words }), el("p", { class: "measured" }));
  const up = el("button", { type: "button", class: "up", tabindex: "-1", onclick: () => move(c.id, -1) });
  const down = el("button", { type: "button", class: "down", tabindex: "-1", onclick: () => move(c.id, +1) });
  const tie = el("input", { type: "checkbox", class: "tie", tabindex: "-1",
    onchange: e => toggleTie(c.id, e.target.checked) });
  li.append(el("div", { class: "card-controls" }, up, el("label", { class: "tie-toggle" }, tie, " tie with previous"), down));
  if (c.rationale) li.title = c.rationale;
  li.addEventListener("keydown", e => {
    if (e.target !== li) return;
    if (e.key === "ArrowLeft" || e.key === "ArrowUp") { e.preventDefault(); move(c.id, -1); }
    else if (e.key === "ArrowRight" || e.key === "ArrowDown") { e.preventDefault(); move(c.id, +1); }
    else if (e.key === "Home") { e.preventDefault(); move(c.id, -state.order.indexOf(c.id)); }
    else if (e.key === "End") { e.preventDefault(); move(c.id, state.order.length - 1 - state.order.indexOf(c.id)); }
    else if (e.key === "t" || e.key === "T" || e.key === "=") { e.preventDefault(); toggleTie(c.id); }
  });
  const after = (e, r) => isVertical() ? e.clientY > r.top + r.height / 2 : e.clientX > r.left + r.width / 2;
  li.addEventListener("dragstart", e => {
    if (viewOnly()) { e.preventDefault(); return; }
    e.dataTransfer.setData("text/plain", c.id); e.dataTransfer.effectAllowed = "move";
    li.classList.add("dragging");
  });
  li.addEventListener("dragend", () => { li.classList.remove("dragging"); clearDrop(); });
  li.addEventListener("dragover", e => {
    e.preventDefault(); e.dataTransfer.dropEffect = "move";
    clearDrop(); li.classList.add(after(e, li.getBoundingClientRect()) ? "drop-after" : "drop-before");
  });
  li.addEventListener("dragleave", () => li.classList.remove("drop-before", "drop-after"));
  li.addEventListener("drop", e => {
    e.preventDefault();
    const dragged = e.dataTransfer.getData("text/plain"), isAfter = after(e, li.getBoundingClientRect());
    clearDrop();
    if (!dragged || dragged === c.id || !state.order.includes(dragged) || viewOnly()) return;
    state.order.splice(state.order.indexOf(dragged), 1);
    const j = state.order.indexOf(c.id) + (isAfter ? 1 : 0);
    state.order.splice(j, 0, dragged);
    if (state.tie.has(state.order[0])) state.tie.delete(state.order[0]);
    edited();
    announce(`${labelOf(dragged)} moved to place ${j + 1}. Ranking: ${rankingText()}`);
  });
  return li;
}

function clearDrop() { $$(".drop-before, .drop-after").forEach(e => e.classList.remove("drop-before", "drop-after")); }

// One column (a phone): the move buttons point up and down; otherwise left and right.
function updateAxis() {
  const ol = $("#cards"), cards = ol.querySelectorAll(".card");
  const vertical = cards.length > 1 && cards[1].offsetTop > cards[0].offsetTop + 10;
  ol.dataset.axis = vertical ? "vertical" : "horizontal";
  for (const li of cards) {
    const label = li.querySelector(".label").textContent;
    li.querySelector(".up").textContent = vertical ? "▲" : "◀";
    li.querySelector(".down").textContent = vertical ? "▼" : "▶";
    li.querySelector(".up").setAttribute("aria-label", `Move ${label} ${vertical ? "up" : "left"} (better)`);
    li.querySelector(".down").setAttribute("aria-label", `Move ${label} ${vertical ? "down" : "right"} (worse)`);
  }
}

function layoutCards() {
  const ol = $("#cards");
  let place = 0;
  const locked = viewOnly();
  state.order.forEach((id, i) => {
    const li = ol.querySelector(`.card[data-id="${id}"]`), c = candidate(id);
    const tied = i > 0 && state.tie.has(id);
    if (!tied) place = i + 1;
    li.querySelector(".rank").textContent = tied ? `= ${place}` : `#${place}`;
    li.classList.toggle("tied", tied);
    const box = li.querySelector(".tie");
    box.checked = tied; box.disabled = i === 0 || locked;
    li.querySelector(".up").disabled = i === 0 || locked;
    li.querySelector(".down").disabled = i === state.order.length - 1 || locked;
    li.draggable = !locked;
    li.setAttribute("aria-label", `Candidate ${c.label}, place ${place}${tied ? ", tied" : ""}` +
      `${c.relation ? `, ${c.relation}` : ""}: ${c.omega_words}`);
    li.querySelector(".measured").textContent = measuredText(c.summary) + (c.summary && c.summary.fell ? " · fell" : "");
    li.querySelector(".measured").classList.toggle("warn", !!(c.summary && c.summary.fell));
    // DOM order = ranking order; a node is moved only if out of place (moving drops its focus)
    if (ol.children[i] !== li) ol.insertBefore(li, ol.children[i] || null);
  });
  $("#ranking-text").textContent = `Ranking: ${rankingText()}`;
  updateAxis();
}

// Lay out a round's candidates; each plays from its inline preview poses or its URL.
function showCandidates(data, { ranking = null } = {}) {
  state.changed = true;
  state.round = data.round; state.latest = Math.max(state.latest, data.round);
  state.candidates = data.candidates.map(c => ({ ...c }));
  state.order = data.candidates.map(c => c.id); state.tie = new Set(); state.touched = false;
  if (ranking) {
    state.order = ranking.flat();
    ranking.forEach(g => g.slice(1).forEach(id => state.tie.add(id)));
    state.touched = true;
  }
  $("#round-label").textContent = `round ${data.round}`;
  const lineage = $("#lineage");
  if (data.relative_to) {
    lineage.hidden = false;
    lineage.textContent = `Round ${data.round} starts from your last result (round ${data.relative_to.round}: ` +
      `${data.relative_to.omega_words}). Each card says how it differs from it.`;
  } else lineage.hidden = true;
  const ol = $("#cards");
  ol.innerHTML = ""; delete ol.dataset.ready;
  for (const c of data.candidates) ol.appendChild(buildCard(c));
  layoutCards();
  $("#learn-confirm").hidden = true;
  $("#rank").hidden = false;
  for (const c of data.candidates) {
    const canvas = ol.querySelector(`.card[data-id="${c.id}"] canvas`);
    play(canvas, c.poses || c.video_url, { partial: !!c.poses });
  }
  ol.dataset.playing = String(data.round);
}

// The whole rollouts of the candidates on screen (after a preview): measured figures, full clips.
async function finishCandidates(data) {
  const ol = $("#cards");
  for (const c of data.candidates) Object.assign(candidate(c.id), c);
  layoutCards();
  await Promise.all(data.candidates.map(c =>
    continueWith(ol.querySelector(`.card[data-id="${c.id}"] canvas`), c.video_url)));
  ol.dataset.ready = String(data.round);
  document.body.dataset.mode = await renderMode();
}

// ---- the learned behaviour -----------------------------------------------------------------------
function pct(x) { return `${Math.round(100 * x)} %`; }

function showResultInfo(r) {
  state.changed = true;
  state.result = r;
  $("#learned").hidden = false;
  $("#learned-round").textContent = `round ${r.round}`;
  $("#learned-words").textContent = `It learned: ${r.omega_words}.`;
  const conf = r.confidence;
  $("#confidence-summary").textContent = conf.summary;
  const dl = $("#confidence");
  dl.innerHTML = "";
  for (const item of conf.items) {
    const width = Math.round(100 * Math.max(0.04, Math.min(1, item.certainty)));
    dl.append(el("dt", { text: capital(item.name) }),
      el("dd", {}, el("span", { class: "bar", "aria-hidden": "true" }, el("i", { style: `width: ${width}%` })),
        el("span", { class: `level ${item.level.replace(" ", "-")}`, text: item.level }),
        el("span", { class: "value" }, item.value, " ", el("span", { class: "spread", text: `(${item.spread})` }))));
  }
  const details = $("#details-list");
  details.innerHTML = "";
  const add = (k, v) => details.append(el("dt", { text: k }), el("dd", { text: v }));
  add("Agreement with your ranking", r.accuracy === null || r.accuracy === undefined ? "n/a (only ties)" :
    `${pct(r.accuracy)} of the pairs you ordered come out in your order`);
  add("Fit loss", r.loss.toFixed(3));
  add("Gait weights", Object.entries(r.gait_weights).map(([g, w]) => `${g} ${w.toFixed(2)}`).join(", "));
  if (r.gait_probabilities) add("Gait probabilities", Object.entries(r.gait_probabilities).map(([g, p]) => `${g} ${pct(p)}`).join(", "));
  const u = r.uncertainty || {}, deg = x => (x * 180 / Math.PI).toFixed(0);
  add("Spread (one standard deviation)", `speed ${u.velocity == null ? "not pinned down" : `± ${u.velocity.toFixed(2)} m/s`}, ` +
    `head ${u.pitch == null ? "not pinned down" : `± ${deg(u.pitch)}°`}`);
  add("Omega (as deployed)", `[${r.omega_deployed.map(x => x.toFixed(3)).join(", ")}]`);
  if (r.summary) add("Measured in the simulation", `${measuredText(r.summary).replace(/^measured /, "")}${r.summary.fell ? ", fell" : ""}`);
  const robot = r.robot;
  $("#robot-text").textContent = `Activate the controller ${robot.controller} (the others off), then publish ` +
    `/cmd_pose and /cmd_vel; the controller fades the policy in over about 2 s.`;
  $("#robot-shell").textContent = robot.shell.join("\n");
  $("#robot-stop").textContent = robot.stop.join("   then   ");
  say("#copy-note", "");
  if (r.mp4_url) $("#learned-mp4").href = r.mp4_url;
  $("#learned-mp4").hidden = !r.mp4_url;
  updateControls();
}

async function showResult(r) {
  showResultInfo(r);
  const status = $("#learned-status");
  status.dataset.state = "loading"; status.textContent = "Loading the learned behaviour…";
  await play($("#learned-canvas"), r.video_url);
  status.dataset.state = "playing";
  status.textContent = `Playing what it learned in round ${r.round}`;
}

function hideResult() {
  state.result = null;
  $("#learned").hidden = true;
  stop($("#learned-canvas"));
}

// ---- rounds so far: each round's learned behaviour, side by side ------------------------------
function renderRounds() {
  const h = state.history, box = $("#rounds"), ol = $("#round-list");
  for (const c of ol.querySelectorAll("canvas")) stop(c);
  ol.innerHTML = "";
  if (!h || h.rounds.length < 2) { box.hidden = true; return; }
  box.hidden = false;
  for (const r of h.rounds) {
    const li = el("li", { class: `round-item${r.round === state.round ? " current" : ""}` });
    li.append(el("h3", { text: `Round ${r.round}` }));
    if (r.result) {
      const canvas = el("canvas", { class: "viewer", width: "240", height: "160", role: "img",
        "aria-label": `What round ${r.round} learned, playing` });
      li.append(canvas, el("p", { class: "words", text: r.result.omega_words }),
        el("p", { class: "hint", text: r.result.confidence.summary }));
      play(canvas, r.result.video_url);
    } else li.append(el("p", { class: "hint", text: "Not ranked yet." }));
    const link = el("a", { href: `#session=${h.session_id}&round=${r.round}`, text: `Show round ${r.round}` });
    if (r.round === state.round) link.setAttribute("aria-current", "page");
    li.append(link);
    ol.append(li);
  }
}

function replayRounds() {
  const items = $$("#round-list li");
  state.history.rounds.forEach((r, i) => { if (r.result) play(items[i].querySelector("canvas"), r.result.video_url); });
}

function updateControls() {
  const past = viewOnly();
  const latest = state.history && state.history.rounds.find(r => r.round === state.latest);
  $("#learn").disabled = state.busy || past || !state.candidates.length;
  $("#refine").disabled = state.busy || !latest || !latest.result;
  if (!state.busy) say("#refine-note", latest && !latest.result && state.result ? `Rank round ${state.latest} first, then refine again.` : "");
  $("#save").disabled = state.busy || !state.result;
  const notice = $("#past-round");
  notice.hidden = !past;
  notice.innerHTML = "";
  if (past) {
    notice.append(`This is round ${state.round} of ${state.latest}; it is done and can only be looked at. `,
      el("a", { href: `#session=${state.session}&round=${state.latest}`, text: `Go to round ${state.latest}` }));
  }
}

// ---- sessions: the URL, Back and Forward, recent sessions ----------------------------------------
function urlState() {
  const m = /session=([0-9a-f]+)/.exec(location.hash) || /[?&]session=([0-9a-f]+)/.exec(location.search);
  const r = /round=(\d+)/.exec(location.hash);
  return { session: m ? m[1] : null, round: r ? Number(r[1]) : null };
}

function go(session, round, replace = false) {
  const hash = `#session=${session}&round=${round}`;
  if (location.hash !== hash) history[replace ? "replaceState" : "pushState"](null, "", hash);
}

function remember(session, description) {
  const list = load(RECENT_KEY, []).filter(s => s.id !== session);
  list.unshift({ id: session, description, at: Date.now() });
  keep(RECENT_KEY, list.slice(0, RECENT_MAX));
  renderRecent();
}

function renderRecent() {
  const list = load(RECENT_KEY, []), ul = $("#recent-list");
  ul.innerHTML = "";
  $("#recent").hidden = !list.length;
  for (const s of list) {
    const a = el("a", { href: `#session=${s.id}`, text: s.description });
    if (s.id === state.session) a.setAttribute("aria-current", "page");
    ul.append(el("li", {}, a, el("span", { class: "hint", text: ` ${new Date(s.at).toLocaleString()}` })));
  }
}

function updateCounter() {
  $("#char-count").textContent = `${$("#description").value.length} / ${MAX_DESCRIPTION}`;
}

function blank() {
  state.session = null; state.history = null; state.candidates = []; state.round = state.latest = 0;
  $("#rank").hidden = true; $("#cards").innerHTML = "";
  hideResult(); renderRounds(); renderRecent();
  $("#recent").open = true;
}

// Show what the URL names, from the server: the session's round (its ranking, the result it led
// to) and the rounds so far. Also what the page goes back to when a request fails.
async function showFromUrl({ keepErrors = false } = {}) {
  const gen = ++state.gen;
  const want = urlState();
  if (!keepErrors) clearErrors("#describe-error", "#rank-error", "#learned-error");
  if (!want.session) { blank(); return; }
  const h = await api("GET", `/api/sessions/${want.session}`);
  if (gen !== state.gen) return;
  state.session = h.session_id; state.history = h; state.latest = h.round;
  const r = h.rounds.find(x => x.round === want.round) || h.rounds[h.rounds.length - 1];
  state.description = h.description;
  $("#description").value = h.description; updateCounter();
  $("#n").value = String(h.n);
  showCandidates({ ...r, session_id: h.session_id, description: h.description }, { ranking: r.ranking });
  // the result on screen: this round's, else (a new round not ranked yet) the one it started from
  const result = r.result || [...h.rounds].reverse().find(x => x.round < r.round && x.result)?.result;
  if (result) await showResult(result); else hideResult();
  renderRounds(); updateControls();
  remember(h.session_id, h.description);
  $("#recent").open = false;
  finishCandidates({ round: r.round, candidates: r.candidates });
}

async function refreshHistory() {
  state.history = await api("GET", `/api/sessions/${state.session}`);
  state.latest = state.history.round;
  renderRounds(); updateControls();
}

// ---- actions -------------------------------------------------------------------------------------
async function propose(ev) {
  ev.preventDefault();
  const description = $("#description").value.trim();
  const n = Number($("#n").value);
  if (!description) { showError("#describe-error", "Say what behaviour you want first."); $("#description").focus(); return; }
  if (!Number.isInteger(n) || n < 2 || n > 9) { showError("#describe-error", "Candidates: choose a whole number from 2 to 9."); $("#n").focus(); return; }
  const hadRound = !$("#rank").hidden;
  await busyDo({ note: "#propose-note", panel: "#rank-progress", error: "#describe-error" }, async (progress, gen) => {
    progress.set(`choosing ${n} candidates`);
    $("#rank").hidden = false;
    if (!hadRound) $("#cards").innerHTML = "";
    keepInView($("#propose-note"), $("#rank-progress"));
    let previewed = false;
    const clicked = performance.now();
    const data = await stream("/api/sessions", { description, n }, event => {
      if (gen !== state.gen) return;
      if (event.event === "progress") progress.set(event.text);
      if (event.event === "preview") {
        previewed = true;
        document.body.dataset.candidatesPlayingMs = String(Math.round(performance.now() - clicked));
        state.session = event.session_id; state.history = null; state.latest = 0;
        hideResult(); renderRounds();
        showCandidates(event);
        $("#cards .card").focus({ preventScroll: true });
        keepInView($("#propose-note"), $("#rank-progress"), $("#cards .card canvas"));
      }
    });
    remember(data.session_id, description);
    if (gen !== state.gen) return;
    state.session = data.session_id;
    go(data.session_id, 1);
    if (!previewed) { hideResult(); showCandidates(data); }
    progress.done();
    await refreshHistory();
    await finishCandidates(data);
    if (document.activeElement === document.body) $("#cards .card").focus({ preventScroll: true });
  });
}

function untouchedOrder() {
  return !state.touched && state.order.every((id, i) => id === state.candidates[i].id) && state.tie.size === 0;
}

function learnClicked() {
  if (untouchedOrder()) {
    const labels = state.order.map(labelOf);
    $("#learn-confirm-text").textContent = `You have not reordered anything: learning now says ${labels[0]} is best, ` +
      `then ${labels.slice(1).join(", ")}. Learn from this order?`;
    $("#learn-confirm").hidden = false;
    $("#learn-anyway").focus();
    return;
  }
  learn();
}

async function learn() {
  $("#learn-confirm").hidden = true;
  const session = state.session, round = state.round;
  await busyDo({ note: "#learn-note", panel: "#learned-progress", error: "#rank-error" }, async (progress, gen) => {
    progress.set("learning from your ranking");
    const clicked = performance.now();
    if ($("#learned").hidden) {
      $("#learned").hidden = false;
      $("#learned-status").dataset.state = "loading"; $("#learned-status").textContent = "Learning from your ranking…";
    }
    // the pressed button, the panel that will change and its player stay in sight
    keepInView($("#learn-note"), $("#learned-progress"), $("#learned .viewer-wrap"));
    const status = $("#learned-status");
    const r = await stream(`/api/sessions/${session}/ranking`, { order: groups() }, event => {
      if (gen !== state.gen) return;
      if (event.event === "progress") progress.set(event.text);
      if (event.event === "learned") showResultInfo(event);
      if (event.event === "preview") {
        play($("#learned-canvas"), event.poses, { partial: true });
        status.dataset.state = "playing";
        status.textContent = `Playing the first ${event.preview_seconds} s of what it learned in round ${round}; simulating the rest`;
        $("#learned-h").focus({ preventScroll: true });
        document.body.dataset.learnedPlayingMs = String(Math.round(performance.now() - clicked));
        keepInView($("#learn-note"), $("#learned-progress"), $("#learned .viewer-wrap"));
      }
    });
    if (gen !== state.gen) return;
    showResultInfo(r);
    if ($("#learned-canvas").dataset.partial === "true") await continueWith($("#learned-canvas"), r.video_url);
    else await play($("#learned-canvas"), r.video_url);
    status.dataset.state = "playing";
    status.textContent = `Playing what it learned in round ${r.round}`;
    if (document.activeElement === document.body || document.activeElement === $("#learn")) $("#learned-h").focus({ preventScroll: true });
    await refreshHistory();
  });
}

async function refine() {
  const session = state.session;
  await busyDo({ note: "#refine-note", panel: "#rank-progress", error: "#learned-error" }, async (progress, gen) => {
    progress.set("simulating candidates around what it learned");
    keepInView($("#refine-note"), $("#rank-progress"));
    const shown = event => {
      showCandidates(event);
      $("#rank").scrollIntoView({ block: "start" });
      $("#cards .card").focus({ preventScroll: true });
    };
    let previewed = false;
    const data = await stream(`/api/sessions/${session}/refine`, {}, event => {
      if (gen !== state.gen) return;
      if (event.event === "progress") progress.set(event.text);
      if (event.event === "preview") { previewed = true; shown(event); }
    });
    if (gen !== state.gen) return;
    go(session, data.round);
    if (!previewed) shown(data);
    progress.done();
    await refreshHistory();
    await finishCandidates(data);
  });
}

async function save(name) {
  const session = state.session;
  $("#save-as-new").hidden = true;
  await busyDo({ note: "#save-note", error: "#learned-error" }, async progress => {
    progress.set("saving");
    let b;
    try {
      b = await api("POST", "/api/behaviours", { name, session_id: session });
    } catch (e) {
      if (e.status === 409 && e.data.suggestion) {
        $("#save-new").textContent = `Save as “${e.data.suggestion}”`;
        $("#save-new").dataset.name = e.data.suggestion;
        $("#save-as-new").hidden = false;
      }
      throw e;
    }
    const owned = load(OWNED_KEY, {}); owned[b.id] = session; keep(OWNED_KEY, owned);
    $("#save-name").value = "";
    progress.done();
    say("#save-note", `Saved “${b.name}” to the library.`);
    await refreshLibrary(b.id);
  });
}

// ---- library -------------------------------------------------------------------------------------
async function refreshLibrary(highlight) {
  const data = await api("GET", "/api/behaviours");
  const ul = $("#behaviours"), owned = load(OWNED_KEY, {});
  ul.innerHTML = "";
  if (!data.behaviours.length) { ul.append(el("li", { class: "hint", text: "Nothing saved yet." })); return; }
  for (const b of data.behaviours) {
    const li = el("li", { class: `item${b.id === highlight ? " new" : ""}`, "data-id": b.id });
    const name = el("span", { class: "name", text: b.name });
    const actions = el("span", { class: "actions" },
      el("button", { type: "button", text: "Play", "aria-label": `Play ${b.name}`, onclick: async () => {
        $("#library-viewer").hidden = false;
        $("#library-status").textContent = `${b.name}: ${b.omega_words}`;
        await play($("#library-canvas"), b.video_url);
      } }));
    if (owned[b.id]) {
      actions.append(el("button", { type: "button", text: "Rename", "aria-label": `Rename ${b.name}`, onclick: () => renameForm(li, b, owned[b.id]) }),
        el("button", { type: "button", text: "Delete", "aria-label": `Delete ${b.name}`, onclick: () => deleteConfirm(li, b, owned[b.id]) }));
    }
    actions.append(el("a", { href: b.export_url, download: `${b.name}.json`, text: "Export JSON" }),
      el("a", { href: b.mp4_url, target: "_blank", rel: "noopener", text: "MP4" }));
    li.append(name, actions, el("span", { class: "meta", text: `“${b.description}” → ${b.omega_words}` }));
    ul.append(li);
  }
}

function renameForm(li, b, session) {
  const input = el("input", { type: "text", maxlength: "100", value: b.name, "aria-label": `New name for ${b.name}` });
  const form = el("form", { class: "rename row" }, input, el("button", { type: "submit", text: "Save name" }),
    el("button", { type: "button", text: "Cancel", onclick: () => refreshLibrary() }));
  input.addEventListener("input", () => clearErrors("#library-error"));
  form.addEventListener("submit", async e => {
    e.preventDefault();
    try {
      const out = await api("PATCH", `/api/behaviours/${b.id}`, { name: input.value.trim(), session_id: session });
      say("#library-note", `Renamed to “${out.name}”.`);
      await refreshLibrary(b.id);
    } catch (err) { showError("#library-error", err.message); input.focus(); }
  });
  li.querySelector(".name").replaceWith(form);
  input.focus(); input.select();
}

function deleteConfirm(li, b, session) {
  const box = el("div", { class: "confirm row" }, el("span", { text: `Delete “${b.name}” from the library?` }),
    el("button", { type: "button", class: "danger", text: "Delete", onclick: async () => {
      try {
        await api("DELETE", `/api/behaviours/${b.id}`, { session_id: session });
        const owned = load(OWNED_KEY, {}); delete owned[b.id]; keep(OWNED_KEY, owned);
        say("#library-note", `Deleted “${b.name}”.`);
        await refreshLibrary();
        $("#library-h").focus();
      } catch (err) { showError("#library-error", err.message); }
    } }),
    el("button", { type: "button", text: "Keep it", onclick: () => refreshLibrary() }));
  li.append(box);
  box.querySelector("button").focus();
}

async function copy(text) {
  try { await navigator.clipboard.writeText(text); say("#copy-note", "Copied."); } catch {
    const range = document.createRange(); range.selectNodeContents($("#robot-shell"));
    getSelection().removeAllRanges(); getSelection().addRange(range);
    say("#copy-note", "Selected: press Ctrl+C (or ⌘C) to copy.");
  }
}

function init() {
  $("#describe-form").addEventListener("submit", propose);
  $("#learn").addEventListener("click", learnClicked);
  $("#learn-anyway").addEventListener("click", () => learn());
  $("#learn-cancel").addEventListener("click", () => { $("#learn-confirm").hidden = true; $("#cards .card").focus(); });
  $("#refine").addEventListener("click", refine);
  $("#save-form").addEventListener("submit", ev => {
    ev.preventDefault();
    const name = $("#save-name").value.trim();
    if (!name) { showError("#learned-error", "Give the behaviour a name."); $("#save-name").focus(); return; }
    save(name);
  });
  $("#save-new").addEventListener("click", () => save($("#save-new").dataset.name));
  $("#replay-rounds").addEventListener("click", replayRounds);
  $("#copy-robot").addEventListener("click", () => copy(state.result.robot.shell.join("\n")));
  $("#copy-robot-json").addEventListener("click", () => copy(JSON.stringify(state.result.robot, null, 2)));
  const desc = $("#description");
  desc.addEventListener("input", () => {
    updateCounter();
    if (desc.value.trim()) clearErrors("#describe-error");
  });
  $("#n").addEventListener("input", () => { const n = Number($("#n").value); if (Number.isInteger(n) && n >= 2 && n <= 9) clearErrors("#describe-error"); });
  $("#save-name").addEventListener("input", () => { clearErrors("#learned-error"); $("#save-as-new").hidden = true; say("#save-note", ""); });
  desc.addEventListener("keydown", e => {
    if (e.key === "Enter" && !e.shiftKey) { e.preventDefault(); $("#describe-form").requestSubmit(); }
  });
  window.addEventListener("popstate", () => showFromUrl().catch(e => showError("#describe-error", e.message)));
  window.addEventListener("resize", () => { if (state.candidates.length) updateAxis(); });
  $$(".note").forEach(noteParts);
  loadModel().catch(e => showError("#describe-error", e.message));
  refreshLibrary().catch(e => showError("#library-error", e.message));
  renderRecent();
  if (!urlState().session) $("#recent").open = true;
  showFromUrl().catch(e => showError("#describe-error", `Could not restore that session: ${e.message}`));
  document.body.dataset.app = "ready";
}

init();
