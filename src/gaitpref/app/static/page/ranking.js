// The ranking being made: groups of tied candidates, moves and ties.
import { state } from "/static/page/state.js";
import { $, clearErrors } from "/static/page/dom.js";
import { layoutCards } from "/static/page/cards.js";

export function groups() {
  const out = [];
  state.order.forEach((id, i) => {
    if (i > 0 && state.tie.has(id)) out[out.length - 1].push(id); else out.push([id]);
  });
  return out;
}

export const GAIT_ING = ["trotting", "pacing", "bounding"];
export function gaitOf(omega) { const w = omega.slice(2); return GAIT_ING[w.indexOf(Math.max(...w))]; }
export function candidate(id) { return state.candidates.find(c => c.id === id); }
export function labelOf(id) { return candidate(id).label; }
export function rankingText() { return groups().map(g => g.map(labelOf).join(" = ")).join("  >  "); }
export function announce(msg) { $("#announce").textContent = msg; }
export function viewOnly() { return state.round < state.latest; }

export function edited() {
  state.touched = true;
  $("#learn-confirm").hidden = true;
  clearErrors("#rank-error");
  layoutCards();
}

export function move(id, delta) {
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

export function toggleTie(id, on) {
  if (viewOnly()) return;
  if (state.order.indexOf(id) === 0) on = false;
  if (on === undefined) on = !state.tie.has(id);
  if (on) state.tie.add(id); else state.tie.delete(id);
  edited();
  announce(`${labelOf(id)} ${on ? "ties with the one before it" : "no longer tied"}. Ranking: ${rankingText()}`);
}
