// Progress: beside the pressed control and in the panel that will change.
import { setWaiting } from "/static/viewer.js";
import { state } from "/static/page/state.js";
import { $, el, showError, clearErrors, capital } from "/static/page/dom.js";
import { updateControls } from "/static/page/result.js";
import { showFromUrl } from "/static/page/sessions.js";

export function noteParts(note) {
  if (!note.querySelector(".words")) {
    note.removeAttribute("role"); note.removeAttribute("aria-live");
    note.append(el("span", { class: "spinner", "aria-hidden": "true" }),
      el("span", { class: "words", role: "status" }), el("span", { class: "elapsed", "aria-hidden": "true" }));
  }
  return { words: note.querySelector(".words"), elapsed: note.querySelector(".elapsed") };
}

export function say(noteSel, text) { // a lasting message in a control's note, no spinner
  const note = $(noteSel), parts = noteParts(note);
  note.classList.remove("busy"); parts.words.textContent = text || ""; parts.elapsed.textContent = "";
}

export function startProgress(noteSel, panelSel) {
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

export function setBusy(busy) {
  state.busy = busy;
  for (const id of ["#propose", "#learn", "#learn-anyway", "#refine", "#save", "#save-new"]) $(id).disabled = busy;
  updateControls();
}

// Run fn(progress) as the page's one request at a time; a failure is shown in errorSel and the
// page goes back to what the server holds (a failed request never hides an earlier result).
export async function busyDo({ note, panel, error }, fn) {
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
