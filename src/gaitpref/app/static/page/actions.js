// What the buttons do: describe, learn, refine, save.
import { api, stream } from "/static/api.js";
import { play, continueWith } from "/static/viewer.js";
import { OWNED_KEY, state } from "/static/page/state.js";
import { $, load, keep, showError, keepInView } from "/static/page/dom.js";
import { say, busyDo } from "/static/page/progress.js";
import { groups, labelOf } from "/static/page/ranking.js";
import { showCandidates, finishCandidates } from "/static/page/cards.js";
import { showResultInfo, hideResult, renderRounds } from "/static/page/result.js";
import { go, remember, clearSessionMessages, showUnderstanding, refreshHistory } from "/static/page/sessions.js";
import { refreshLibrary } from "/static/page/library.js";

export async function propose(ev) {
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

export function untouchedOrder() {
  return !state.touched && state.order.every((id, i) => id === state.candidates[i].id) && state.tie.size === 0;
}

export function learnClicked() {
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

export async function learn() {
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
    if ($("#learned-canvas").dataset.partial === "true") await continueWith($("#learned-canvas"), r.poses_url);
    else {
      const h = await play($("#learned-canvas"), r.poses_url);
      h.moving.then(t => { document.body.dataset.learnedPlayingMs = String(Math.round(t - clicked)); });
    }
    status.dataset.state = "playing";
    status.textContent = `Playing what it learned in round ${r.round}`;
    if (document.activeElement === document.body || document.activeElement === $("#learn")) $("#learned-h").focus({ preventScroll: true });
    await refreshHistory();
  });
}

export async function refine() {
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

export async function save(name) {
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
