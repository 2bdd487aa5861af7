// The page: describe -> rank (drag or keyboard, ties) -> learn -> refine / save, using only
// the JSON API. The URL says what is on screen (#session=ID&round=N), so Back and Forward walk
// through sessions and rounds and a reload restores them. Requests that simulate are streamed
// (api.js): the cards and the learned behaviour play from the first seconds while the rest is
// still being simulated, and every wait shows what is happening beside the pressed control and
// in the panel that will change.
import { api, stream } from "/static/api.js";
import { play, continueWith, loadModel, renderMode, setWaiting, stop, warmUp } from "/static/viewer.js";

const $ = sel => document.querySelector(sel);
const $$ = sel => [...document.querySelectorAll(sel)];
const MAX_DESCRIPTION = 500;
const RECENT_KEY = "gaitpref.recent", OWNED_KEY = "gaitpref.owned", RECENT_MAX = 8;
const POLL_MS = 1000; // a reloaded page asks this often how a session's running request goes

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
  updateControls();
}

// Run fn(progress) as the page's one request at a time; a failure is shown in errorSel and the
// page goes back to what the server holds (a failed request never hides an earlier result).
async function busyDo({ note, panel, error }, fn) {
  if (state.busy) return;
  setBusy(true);
  clearErrors("#describe-error", "#rank-error", "#learned-error");
  if (note !== "#save-note") say("#save-note", ""); // "Saved X" was about the result before this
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
    dropAt(dragged, c.id, isAfter);
  });
  // Touch and pen: pointer events (a phone sends no HTML drag events). The card's top bar is
  // the handle (touch-action: none), so a swipe anywhere else still scrolls the page.
  head.addEventListener("pointerdown", e => {
    if (e.pointerType === "mouse" || viewOnly()) return;
    e.preventDefault();
    document.body.dataset.input = "touch";
    head.setPointerCapture(e.pointerId);
    li.classList.add("touch-dragging");
    let target = null, isAfter = false;
    const over = ev => {
      clearDrop();
      if (ev.clientY < 48) window.scrollBy(0, -16); else if (ev.clientY > window.innerHeight - 48) window.scrollBy(0, 16);
      // over a gap between cards (or the page scrolled under the finger) the last place holds
      const under = document.elementFromPoint(ev.clientX, ev.clientY), card = under && under.closest("#cards .card");
      if (card === li) target = null;
      else if (card) { target = card; isAfter = after(ev, card.getBoundingClientRect()); }
      if (target) target.classList.add(isAfter ? "drop-after" : "drop-before");
    };
    const end = ev => {
      for (const [k, f] of [["pointermove", over], ["pointerup", end], ["pointercancel", end]]) head.removeEventListener(k, f);
      li.classList.remove("touch-dragging"); clearDrop();
      if (target && ev.type === "pointerup") { dropAt(c.id, target.dataset.id, isAfter); li.focus({ preventScroll: true }); }
    };
    for (const [k, f] of [["pointermove", over], ["pointerup", end], ["pointercancel", end]]) head.addEventListener(k, f);
  });
  return li;
}

// Put candidate `dragged` just before (or after) candidate `onto`: a mouse drop or a touch drag.
function dropAt(dragged, onto, isAfter) {
  if (!dragged || dragged === onto || !state.order.includes(dragged) || viewOnly()) return;
  state.order.splice(state.order.indexOf(dragged), 1);
  const j = state.order.indexOf(onto) + (isAfter ? 1 : 0);
  state.order.splice(j, 0, dragged);
  if (state.tie.has(state.order[0])) state.tie.delete(state.order[0]);
  edited();
  announce(`${labelOf(dragged)} moved to place ${j + 1}. Ranking: ${rankingText()}`);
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
  const playing = data.candidates.map(c =>
    play(ol.querySelector(`.card[data-id="${c.id}"] canvas`), c.poses || c.video_url, { partial: !!c.poses }));
  ol.dataset.playing = String(data.round);
  // when every card shows motion: what a person sees as "the candidates are playing"
  return Promise.all(playing.map(h => h.then(x => x.moving))).then(times => Math.max(...times));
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
    `${pct(r.accuracy)} of the pairs you ordered: the learned speed, head angle and gait are nearer the one you put first`);
  add("Fit loss", r.loss.toFixed(3));
  add("Gait weights", Object.entries(r.gait_weights).map(([g, w]) => `${g} ${w.toFixed(2)}`).join(", "));
  if (r.gait_probabilities) add("Gait probabilities", Object.entries(r.gait_probabilities).map(([g, p]) => `${g} ${pct(p)}`).join(", "));
  const u = r.uncertainty || {}, deg = x => (x * 180 / Math.PI).toFixed(0);
  add("Spread (one standard deviation)", `speed ${u.velocity == null ? "not pinned down" : `± ${u.velocity.toFixed(2)} m/s`}, ` +
    `head ${u.pitch == null ? "not pinned down" : `± ${deg(u.pitch)}°`}`);
  add("Omega (as deployed)", `[${r.omega_deployed.map(x => x.toFixed(3)).join(", ")}]`);
  if (r.summary) add("Measured in the simulation", `${measuredText(r.summary).replace(/^measured /, "")}${r.summary.fell ? ", fell" : ""}`);
  renderRobot(r.robot);
  if (r.mp4_url) $("#learned-mp4").href = r.mp4_url;
  $("#learned-mp4").hidden = !r.mp4_url;
  updateControls();
}

// The robot's steps as an owner follows them: the one-time install, then this behaviour's
// commands in order, each with the terminal it runs in (a `pub -r` runs until Ctrl-C).
function renderRobot(robot) {
  const step = (title, where, commands, note) => el("li", {}, el("strong", { text: title }),
    where ? el("span", { class: "where", text: ` (${where})` }) : "",
    el("pre", { class: "shell", text: commands.join("\n") }), note ? el("p", { class: "hint", text: capital(note) + "." }) : "");
  $("#robot-install-steps").replaceChildren(...robot.install.map(s => step(s.title, s.where, s.commands, s.note)));
  $("#robot-steps").replaceChildren(...robot.steps.map(s => step(s.title, `terminal ${s.terminal}`, s.commands, s.note)));
  $("#robot-text").textContent = `It runs as the controller ${robot.controller}; terminal 1 keeps the robot's launch running. ` +
    "Open terminals 2 and 3 on the robot (ssh), with the workspace sourced.";
  $("#robot-shell").textContent = robot.script;
  say("#copy-note", "");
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
  // "rank round N first" holds only while nothing runs: it goes once round N is being learned
  if (!$("#refine-note").classList.contains("busy")) {
    say("#refine-note", !state.busy && latest && !latest.result && state.result ? `Rank round ${state.latest} first, then refine again.` : "");
  }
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

// Characters as the server counts them (code points: an emoji is one).
function chars(text) { return [...text].length; }

function updateCounter() {
  $("#char-count").textContent = `${chars($("#description").value)} / ${MAX_DESCRIPTION}`;
}

// Text over the limit (a paste, a drop) is cut here, never silently by the browser: the note
// says so beside the description until the text is edited again.
function cutNote(was) {
  const note = $("#cut-note");
  note.hidden = !was;
  note.textContent = was ? `Cut to ${MAX_DESCRIPTION} characters: the text was ${was} characters long, and only ` +
    `its first ${MAX_DESCRIPTION} are used.` : "";
  updateDescriptionNote();
}

function descriptionEdited() {
  const desc = $("#description"), n = chars(desc.value);
  if (n > MAX_DESCRIPTION) { desc.value = [...desc.value].slice(0, MAX_DESCRIPTION).join(""); cutNote(n); }
  else if (!$("#cut-note").hidden) cutNote(0);
  // "not understood" was said of the session's description, not of new text
  if (desc.value.trim() !== state.description) showUnderstanding(null);
  updateCounter();
  if (desc.value.trim()) clearErrors("#describe-error");
}

function blank() {
  state.session = null; state.history = null; state.candidates = []; state.round = state.latest = 0;
  $("#rank").hidden = true; $("#cards").innerHTML = "";
  hideResult(); renderRounds(); renderRecent();
  $("#recent").open = true;
}

// Messages belong to the session on screen: they go when another session (or none) is shown.
function clearSessionMessages() {
  clearErrors("#describe-error", "#rank-error", "#learned-error", "#library-error");
  for (const note of ["#save-note", "#library-note", "#copy-note", "#refine-note"]) {
    if (!$(note).classList.contains("busy")) say(note, "");
  }
  $("#save-as-new").hidden = true; $("#learn-confirm").hidden = true;
  showUnderstanding(null);
}

// Beside the description: whether the generator understood it (the offline prior says so
// when it is far from every behaviour it knows: another language, emoji, gibberish).
function showUnderstanding(u) {
  const note = $("#understood-note");
  note.hidden = !(u && u.understood === false);
  note.textContent = note.hidden ? "" : "This description was not understood: it is far from every behaviour " +
    `the app knows (the closest, “${u.nearest}”, matches ${Math.round(100 * u.match)} %), so these candidates are ` +
    "a broad guess. Describe it in English words: how fast, which way, head up or down, a trot, pace or bound.";
  updateDescriptionNote();
}
function updateDescriptionNote() {
  $("#description-note").hidden = $("#understood-note").hidden && $("#cut-note").hidden;
}

// Show what the URL names, from the server: the session's round (its ranking, the result it led
// to) and the rounds so far; a request of the session still running is waited for again (a
// reload at any moment of a wait comes back to it). Also what the page goes back to when a
// request fails.
async function showFromUrl({ keepErrors = false } = {}) {
  const gen = ++state.gen;
  if (state.stopResume) state.stopResume();
  const want = urlState();
  if (!keepErrors) clearErrors("#describe-error", "#rank-error", "#learned-error", "#library-error");
  if (want.session !== state.session) { // nothing of the last session stays while this one loads
    clearSessionMessages();
    state.session = want.session; state.history = null; state.candidates = []; state.round = state.latest = 0;
    $("#rank").hidden = true; $("#cards").innerHTML = ""; hideResult(); renderRounds();
  }
  if (!want.session) { blank(); refreshLibrary().catch(() => {}); return; }
  const h = await api("GET", `/api/sessions/${want.session}`);
  if (gen !== state.gen) return;
  state.session = h.session_id; state.history = h; state.latest = h.round;
  state.description = h.description;
  $("#description").value = h.description; updateCounter(); cutNote(0);
  $("#n").value = String(h.n);
  showUnderstanding(h.understanding);
  remember(h.session_id, h.description);
  $("#recent").open = false;
  refreshLibrary().catch(e => showError("#library-error", e.message));
  if (!h.rounds.length) { // a new session: its first round is being made, or a stop cut it off
    renderRounds(); updateControls();
    if (h.working) await resume(h, gen);
    else showError("#describe-error", "This session's candidates were never finished: the server stopped or " +
      "failed before they were ready. Press Show candidates to try again.");
    return;
  }
  const r = h.rounds.find(x => x.round === want.round) || h.rounds[h.rounds.length - 1];
  showCandidates({ ...r, session_id: h.session_id, description: h.description }, { ranking: r.ranking });
  // the result on screen: this round's, else (a new round not ranked yet) the one it started from
  const result = r.result || [...h.rounds].reverse().find(x => x.round < r.round && x.result)?.result;
  if (result) await showResult(result); else hideResult();
  if (gen !== state.gen) return;
  renderRounds(); updateControls();
  finishCandidates({ round: r.round, candidates: r.candidates });
  if (h.working) await resume(h, gen);
}

// A session whose request is still running when the page (re)loads it: the wait as the
// request's own page showed it (progress beside the control and in the panel that will
// change, the preview playing), asked about every POLL_MS, then what it made.
async function resume(h, gen) {
  const w = h.working;
  const where = w.kind === "result" ? ["#learn-note", "#learned-progress"]
    : [w.round === 1 ? "#propose-note" : "#refine-note", "#rank-progress"];
  setBusy(true);
  const progress = startProgress(...where);
  let finished = false;
  const end = () => { if (!finished) { finished = true; progress.done(); setBusy(false); state.stopResume = null; } };
  state.stopResume = end;
  document.body.dataset.resumed = w.kind;
  let previewed = false, learned = false, cur = h;
  try {
    if (w.kind === "round") { $("#rank").hidden = false; keepInView($(where[0]), $("#rank-progress")); }
    while (cur.working && cur.working.kind === w.kind && cur.working.round === w.round) {
      const x = cur.working;
      progress.set(x.text);
      if (x.kind === "round" && x.preview && !previewed) {
        previewed = true;
        showCandidates(x.preview);
      } else if (x.kind === "result") {
        $("#learned").hidden = false;
        if (x.learned && !learned) { learned = true; showResultInfo(x.learned); }
        if (x.preview && !previewed) {
          previewed = true;
          play($("#learned-canvas"), x.preview.poses, { partial: true });
          $("#learned-status").dataset.state = "playing";
          $("#learned-status").textContent = `Playing the first ${x.preview.preview_seconds} s of what it learned in round ${x.round}; simulating the rest`;
        }
      }
      await new Promise(done => setTimeout(done, POLL_MS));
      if (gen !== state.gen) return;
      cur = await api("GET", `/api/sessions/${h.session_id}`);
      if (gen !== state.gen) return;
    }
  } catch (e) {
    if (gen === state.gen) showError(w.kind === "result" ? "#rank-error" : "#describe-error", e.message);
    return;
  } finally {
    delete document.body.dataset.resumed;
    if (gen === state.gen) end();
  }
  if (w.kind === "round") go(h.session_id, w.round, true);
  await showFromUrl();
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
    delete document.body.dataset.candidatesPlayingMs;
    const data = await stream("/api/sessions", { description, n }, event => {
      if (gen !== state.gen) return;
      if (event.event === "progress") progress.set(event.text);
      if (event.event === "session") {
        // the session exists from now: in the URL and the recent list, so a reload finds it
        state.changed = true; // a failure from now shows this session, which exists
        state.session = event.session_id; state.description = description; state.history = null; state.latest = 0;
        clearSessionMessages(); showUnderstanding(event.understanding);
        hideResult(); renderRounds();
        go(event.session_id, 1);
        remember(event.session_id, description);
      }
      if (event.event === "preview") {
        previewed = true;
        showCandidates(event).then(t => { document.body.dataset.candidatesPlayingMs = String(Math.round(t - clicked)); });
        $("#cards .card").focus({ preventScroll: true });
        keepInView($("#propose-note"), $("#rank-progress"), $("#cards .card canvas"));
      }
    });
    if (gen !== state.gen) return;
    state.session = data.session_id;
    go(data.session_id, 1, true);
    if (!previewed) {
      hideResult();
      showCandidates(data).then(t => { document.body.dataset.candidatesPlayingMs = String(Math.round(t - clicked)); });
    }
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
    delete document.body.dataset.learnedPlayingMs;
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
        play($("#learned-canvas"), event.poses, { partial: true }).then(h => h.moving).then(t => {
          document.body.dataset.learnedPlayingMs = String(Math.round(t - clicked)); });
        status.dataset.state = "playing";
        status.textContent = `Playing the first ${event.preview_seconds} s of what it learned in round ${round}; simulating the rest`;
        $("#learned-h").focus({ preventScroll: true });
        keepInView($("#learn-note"), $("#learned-progress"), $("#learned .viewer-wrap"));
      }
    });
    if (gen !== state.gen) return;
    showResultInfo(r);
    if ($("#learned-canvas").dataset.partial === "true") await continueWith($("#learned-canvas"), r.video_url);
    else {
      const h = await play($("#learned-canvas"), r.video_url);
      h.moving.then(t => { document.body.dataset.learnedPlayingMs = String(Math.round(t - clicked)); });
    }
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
      go(session, event.round); // the new round is in the URL from its first frames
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
    await refreshLibrary(b.id);
    if (state.session === session) say("#save-note", `Saved “${b.name}” to the library.`);
  });
}

// ---- library -------------------------------------------------------------------------------------
// Who may change an entry: the session it was saved from (its id is the key). This browser
// knows the entries it saved, and the server lists those of the session on screen.
function editableKeys() {
  const keys = { ...load(OWNED_KEY, {}) };
  if (state.history && state.history.saved) for (const id of state.history.saved) keys[id] = state.history.session_id;
  return keys;
}

// focus: "rename:ID" (its Rename button), "play:ID" (its Play button), or "heading".
async function refreshLibrary(highlight, focus) {
  const data = await api("GET", "/api/behaviours");
  const ul = $("#behaviours"), keys = editableKeys();
  clearErrors("#library-error"); // an error was about a form that is rebuilt now
  ul.innerHTML = "";
  if (!data.behaviours.length) {
    ul.append(el("li", { class: "hint", text: "Nothing saved yet." }));
    if (focus) $("#library-h").focus();
    return;
  }
  for (const b of data.behaviours) {
    const li = el("li", { class: `item${b.id === highlight ? " new" : ""}`, "data-id": b.id });
    const name = el("span", { class: "name", text: b.name });
    const actions = el("span", { class: "actions" },
      el("button", { type: "button", class: "play", text: "Play", "aria-label": `Play ${b.name}`, onclick: async () => {
        $("#library-viewer").hidden = false;
        $("#library-status").textContent = `${b.name}: ${b.omega_words}`;
        await play($("#library-canvas"), b.video_url);
      } }));
    const key = keys[b.id];
    if (key) {
      actions.append(el("button", { type: "button", class: "rename", text: "Rename", "aria-label": `Rename ${b.name}`, onclick: () => renameForm(li, b, key) }),
        el("button", { type: "button", class: "delete", text: "Delete", "aria-label": `Delete ${b.name}`, onclick: () => deleteConfirm(li, b, key) }));
    }
    actions.append(el("a", { href: b.export_url, download: `${b.name}.json`, text: "Export JSON" }),
      el("a", { href: b.mp4_url, target: "_blank", rel: "noopener", text: "MP4" }));
    li.append(name, key ? el("span", { class: "yours", text: "yours" }) : "", actions,
      key ? "" : el("span", { class: "rights", text: "Saved from another session: only that session can rename or delete it." }),
      el("span", { class: "meta", text: `“${b.description}” → ${b.omega_words}` }));
    ul.append(li);
  }
  if (focus === "heading") $("#library-h").focus();
  else if (focus) {
    const [what, id] = focus.split(":");
    const target = ul.querySelector(`li[data-id="${id}"] button.${what}`) || ul.querySelector(`li[data-id="${id}"] button.play`);
    if (target) target.focus();
  }
}

function renameForm(li, b, session) {
  say("#library-note", ""); clearErrors("#library-error");
  const input = el("input", { type: "text", maxlength: "100", value: b.name, "aria-label": `New name for ${b.name}` });
  const cancel = () => refreshLibrary(undefined, `rename:${b.id}`).catch(e => showError("#library-error", e.message));
  const form = el("form", { class: "rename row" }, input, el("button", { type: "submit", text: "Save name" }),
    el("button", { type: "button", text: "Cancel", onclick: cancel }));
  input.addEventListener("input", () => clearErrors("#library-error"));
  input.addEventListener("keydown", e => { if (e.key === "Escape") { e.preventDefault(); cancel(); } });
  form.addEventListener("submit", async e => {
    e.preventDefault();
    try {
      const out = await api("PATCH", `/api/behaviours/${b.id}`, { name: input.value.trim(), session_id: session });
      await refreshLibrary(b.id, `rename:${b.id}`);
      say("#library-note", `Renamed to “${out.name}”.`);
    } catch (err) { showError("#library-error", err.message); input.focus(); }
  });
  li.querySelector(".name").replaceWith(form);
  input.focus(); input.select();
}

function deleteConfirm(li, b, session) {
  say("#library-note", ""); clearErrors("#library-error");
  // after the delete, focus goes to the next entry (else the one before, else the heading)
  const next = li.nextElementSibling || li.previousElementSibling;
  const box = el("div", { class: "confirm row" }, el("span", { text: `Delete “${b.name}” from the library?` }),
    el("button", { type: "button", class: "danger", text: "Delete", onclick: async () => {
      try {
        await api("DELETE", `/api/behaviours/${b.id}`, { session_id: session });
        const owned = load(OWNED_KEY, {}); delete owned[b.id]; keep(OWNED_KEY, owned);
        if (state.history && state.history.saved) state.history.saved = state.history.saved.filter(id => id !== b.id);
        await refreshLibrary(undefined, next && next.dataset.id ? `play:${next.dataset.id}` : "heading");
        say("#library-note", `Deleted “${b.name}”.`);
      } catch (err) { showError("#library-error", err.message); }
    } }),
    el("button", { type: "button", text: "Keep it", onclick: () => refreshLibrary(undefined, `rename:${b.id}`) }));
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
  $("#copy-robot").addEventListener("click", () => copy(state.result.robot.script));
  $("#copy-robot-json").addEventListener("click", () => copy(JSON.stringify(state.result.robot, null, 2)));
  const desc = $("#description");
  desc.addEventListener("input", descriptionEdited);
  $("#n").addEventListener("input", () => { const n = Number($("#n").value); if (Number.isInteger(n) && n >= 2 && n <= 9) clearErrors("#describe-error"); });
  $("#save-name").addEventListener("input", () => { clearErrors("#learned-error"); $("#save-as-new").hidden = true; say("#save-note", ""); });
  desc.addEventListener("keydown", e => {
    if (e.key === "Enter" && !e.shiftKey) { e.preventDefault(); $("#describe-form").requestSubmit(); }
  });
  window.addEventListener("popstate", () => showFromUrl().catch(e => showError("#describe-error", e.message)));
  window.addEventListener("resize", () => { if (state.candidates.length) updateAxis(); });
  $$(".note").forEach(noteParts);
  // help for the way this person ranks: touch (a phone) or mouse and keys
  const coarse = matchMedia("(pointer: coarse)");
  const inputMode = () => { document.body.dataset.input = coarse.matches ? "touch" : "keys"; };
  inputMode(); coarse.addEventListener("change", inputMode);
  loadModel().then(() => new Promise(done => (window.requestIdleCallback || setTimeout)(done))).then(warmUp)
    .catch(e => showError("#describe-error", e.message));
  renderRecent();
  if (!urlState().session) $("#recent").open = true;
  showFromUrl().catch(e => showError("#describe-error", `Could not restore that session: ${e.message}`));
  document.body.dataset.app = "ready";
}

init();
