// The page: describe -> rank (drag or keyboard, ties) -> learn -> refine / save, using only
// the JSON API. The URL says what is on screen (#session=ID&round=N), so Back and Forward walk
// through sessions and rounds and a reload restores them. Requests that simulate are streamed
// (api.js): the cards and the learned behaviour play from the first seconds while the rest is
// still being simulated, and every wait shows what is happening beside the pressed control and
// in the panel that will change.
//
// The page's code is split by job into the plain ES modules of /static/page/ (no build step):
// state (what is on screen), dom (small helpers), progress (waits), ranking (the order being
// made), cards (the candidates), result (the learned behaviour and the rounds so far),
// sessions (URL, history, reloads), actions (the buttons) and library (saved behaviours).
// This one wires the controls to them and starts the page.
import { loadModel, warmUp } from "/static/viewer.js";
import { state } from "/static/page/state.js";
import { $, $$, showError, clearErrors } from "/static/page/dom.js";
import { noteParts, say } from "/static/page/progress.js";
import { updateAxis } from "/static/page/cards.js";
import { replayRounds } from "/static/page/result.js";
import { urlState, renderRecent, descriptionEdited, showFromUrl } from "/static/page/sessions.js";
import { propose, learnClicked, learn, refine, save } from "/static/page/actions.js";
import { copy } from "/static/page/library.js";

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
