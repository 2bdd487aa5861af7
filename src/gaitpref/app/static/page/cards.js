// The candidate cards: built, dragged, laid out and played.
import { play, continueWith, renderMode } from "/static/viewer.js";
import { state } from "/static/page/state.js";
import { $, $$, el, capital } from "/static/page/dom.js";
import { gaitOf, candidate, labelOf, rankingText, announce, viewOnly, edited, move, toggleTie } from "/static/page/ranking.js";

export function measuredText(s) {
  if (!s) return "measuring…";
  const deg = (s.mean_pitch * 180 / Math.PI).toFixed(0);
  return `measured ${s.mean_velocity.toFixed(2)} m/s, head ${deg}°, ${s.gait} match ${(100 * s.gait_match[s.gait]).toFixed(0)} %`;
}

export function isVertical() { return $("#cards").dataset.axis === "vertical"; }

export function buildCard(c) {
  const li = el("li", { class: "card", tabindex: "0", draggable: "true", "data-id": c.id,
    "aria-roledescription": "rankable candidate", "aria-describedby": "rank-help" });
  const head = el("div", { class: "card-head" }, el("span", { class: "rank" }),
    el("span", { class: "label", text: c.label }), el("span", { class: "gait", text: gaitOf(c.omega) }));
  if (c.again) head.append(el("span", { class: "again", text: `again: ${c.again}` }));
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
  rankByKeys(li, c);
  rankByMouse(li, c);
  rankByTouch(li, head, c);
  return li;
}

// whether a pointer at e drops after the card whose box is r (else before it)
function dropsAfter(e, r) {
  return isVertical() ? e.clientY > r.top + r.height / 2 : e.clientX > r.left + r.width / 2;
}

function rankByKeys(li, c) {
  li.addEventListener("keydown", e => {
    if (e.target !== li) return;
    if (e.key === "ArrowLeft" || e.key === "ArrowUp") { e.preventDefault(); move(c.id, -1); }
    else if (e.key === "ArrowRight" || e.key === "ArrowDown") { e.preventDefault(); move(c.id, +1); }
    else if (e.key === "Home") { e.preventDefault(); move(c.id, -state.order.indexOf(c.id)); }
    else if (e.key === "End") { e.preventDefault(); move(c.id, state.order.length - 1 - state.order.indexOf(c.id)); }
    else if (e.key === "t" || e.key === "T" || e.key === "=") { e.preventDefault(); toggleTie(c.id); }
  });
}

function rankByMouse(li, c) {
  li.addEventListener("dragstart", e => {
    if (viewOnly()) { e.preventDefault(); return; }
    e.dataTransfer.setData("text/plain", c.id); e.dataTransfer.effectAllowed = "move";
    li.classList.add("dragging");
  });
  li.addEventListener("dragend", () => { li.classList.remove("dragging"); clearDrop(); });
  li.addEventListener("dragover", e => {
    e.preventDefault(); e.dataTransfer.dropEffect = "move";
    clearDrop(); li.classList.add(dropsAfter(e, li.getBoundingClientRect()) ? "drop-after" : "drop-before");
  });
  li.addEventListener("dragleave", () => li.classList.remove("drop-before", "drop-after"));
  li.addEventListener("drop", e => {
    e.preventDefault();
    const dragged = e.dataTransfer.getData("text/plain"), isAfter = dropsAfter(e, li.getBoundingClientRect());
    clearDrop();
    dropAt(dragged, c.id, isAfter);
  });
}

// Touch and pen: pointer events (a phone sends no HTML drag events). The card's top bar is
// the handle (touch-action: none), so a swipe anywhere else still scrolls the page.
function rankByTouch(li, head, c) {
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
      else if (card) { target = card; isAfter = dropsAfter(ev, card.getBoundingClientRect()); }
      if (target) target.classList.add(isAfter ? "drop-after" : "drop-before");
    };
    const end = ev => {
      for (const [k, f] of [["pointermove", over], ["pointerup", end], ["pointercancel", end]]) head.removeEventListener(k, f);
      li.classList.remove("touch-dragging"); clearDrop();
      if (target && ev.type === "pointerup") { dropAt(c.id, target.dataset.id, isAfter); li.focus({ preventScroll: true }); }
    };
    for (const [k, f] of [["pointermove", over], ["pointerup", end], ["pointercancel", end]]) head.addEventListener(k, f);
  });
}

// Put candidate `dragged` just before (or after) candidate `onto`: a mouse drop or a touch drag.
export function dropAt(dragged, onto, isAfter) {
  if (!dragged || dragged === onto || !state.order.includes(dragged) || viewOnly()) return;
  state.order.splice(state.order.indexOf(dragged), 1);
  const j = state.order.indexOf(onto) + (isAfter ? 1 : 0);
  state.order.splice(j, 0, dragged);
  if (state.tie.has(state.order[0])) state.tie.delete(state.order[0]);
  edited();
  announce(`${labelOf(dragged)} moved to place ${j + 1}. Ranking: ${rankingText()}`);
}

export function clearDrop() { $$(".drop-before, .drop-after").forEach(e => e.classList.remove("drop-before", "drop-after")); }

// One column (a phone): the move buttons point up and down; otherwise left and right.
export function updateAxis() {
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

export function layoutCards() {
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
export function showCandidates(data, { ranking = null } = {}) {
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
    play(ol.querySelector(`.card[data-id="${c.id}"] canvas`), c.poses || c.poses_url, { partial: !!c.poses }));
  ol.dataset.playing = String(data.round);
  // when every card shows motion: what a person sees as "the candidates are playing"
  return Promise.all(playing.map(h => h.then(x => x.moving))).then(times => Math.max(...times));
}

// The whole rollouts of the candidates on screen (after a preview): measured figures, full clips.
export async function finishCandidates(data) {
  const ol = $("#cards");
  for (const c of data.candidates) Object.assign(candidate(c.id), c);
  layoutCards();
  await Promise.all(data.candidates.map(c =>
    continueWith(ol.querySelector(`.card[data-id="${c.id}"] canvas`), c.poses_url)));
  ol.dataset.ready = String(data.round);
  document.body.dataset.mode = await renderMode();
}
