// Sessions: the URL, Back and Forward, recent sessions, a reload that finds a running request.
import { api } from "/static/api.js";
import { play } from "/static/viewer.js";
import { MAX_DESCRIPTION, RECENT_KEY, RECENT_MAX, POLL_MS, state } from "/static/page/state.js";
import { $, el, load, keep, showError, clearErrors, keepInView } from "/static/page/dom.js";
import { say, startProgress, setBusy } from "/static/page/progress.js";
import { showCandidates, finishCandidates } from "/static/page/cards.js";
import { showResultInfo, showResult, hideResult, renderRounds, updateControls } from "/static/page/result.js";
import { refreshLibrary } from "/static/page/library.js";

export function urlState() {
  const m = /session=([0-9a-f]+)/.exec(location.hash) || /[?&]session=([0-9a-f]+)/.exec(location.search);
  const r = /round=(\d+)/.exec(location.hash);
  return { session: m ? m[1] : null, round: r ? Number(r[1]) : null };
}

export function go(session, round, replace = false) {
  const hash = `#session=${session}&round=${round}`;
  if (location.hash !== hash) history[replace ? "replaceState" : "pushState"](null, "", hash);
}

export function remember(session, description) {
  const list = load(RECENT_KEY, []).filter(s => s.id !== session);
  list.unshift({ id: session, description, at: Date.now() });
  keep(RECENT_KEY, list.slice(0, RECENT_MAX));
  renderRecent();
}

export function renderRecent() {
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
export function chars(text) { return [...text].length; }

export function updateCounter() {
  $("#char-count").textContent = `${chars($("#description").value)} / ${MAX_DESCRIPTION}`;
}

// Text over the limit (a paste, a drop) is cut here, never silently by the browser: the note
// says so beside the description until the text is edited again.
export function cutNote(was) {
  const note = $("#cut-note");
  note.hidden = !was;
  note.textContent = was ? `Cut to ${MAX_DESCRIPTION} characters: the text was ${was} characters long, and only ` +
    `its first ${MAX_DESCRIPTION} are used.` : "";
  updateDescriptionNote();
}

export function descriptionEdited() {
  const desc = $("#description"), n = chars(desc.value);
  if (n > MAX_DESCRIPTION) { desc.value = [...desc.value].slice(0, MAX_DESCRIPTION).join(""); cutNote(n); }
  else if (!$("#cut-note").hidden) cutNote(0);
  // "not understood" was said of the session's description, not of new text
  if (desc.value.trim() !== state.description) showUnderstanding(null);
  updateCounter();
  if (desc.value.trim()) clearErrors("#describe-error");
}

export function blank() {
  state.session = null; state.history = null; state.candidates = []; state.round = state.latest = 0;
  $("#rank").hidden = true; $("#cards").innerHTML = "";
  hideResult(); renderRounds(); renderRecent();
  $("#recent").open = true;
}

// Messages belong to the session on screen: they go when another session (or none) is shown.
export function clearSessionMessages() {
  clearErrors("#describe-error", "#rank-error", "#learned-error", "#library-error");
  for (const note of ["#save-note", "#library-note", "#copy-note", "#refine-note"]) {
    if (!$(note).classList.contains("busy")) say(note, "");
  }
  $("#save-as-new").hidden = true; $("#learn-confirm").hidden = true;
  showUnderstanding(null);
}

// Beside the description: whether the generator understood it (the offline prior says so
// when it is far from every behaviour it knows: another language, emoji, gibberish).
export function showUnderstanding(u) {
  const note = $("#understood-note");
  note.hidden = !(u && u.understood === false);
  note.textContent = note.hidden ? "" : "This description was not understood: it is far from every behaviour " +
    `the app knows (the closest, “${u.nearest}”, matches ${Math.round(100 * u.match)} %), so these candidates are ` +
    "a broad guess. Describe it in English words: how fast, which way, head up or down, a trot, pace or bound.";
  updateDescriptionNote();
}
export function updateDescriptionNote() {
  $("#description-note").hidden = $("#understood-note").hidden && $("#cut-note").hidden;
}

// Show what the URL names, from the server: the session's round (its ranking, the result it led
// to) and the rounds so far; a request of the session still running is waited for again (a
// reload at any moment of a wait comes back to it). Also what the page goes back to when a
// request fails.
export async function showFromUrl({ keepErrors = false } = {}) {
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
export async function resume(h, gen) {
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

export async function refreshHistory() {
  state.history = await api("GET", `/api/sessions/${state.session}`);
  state.latest = state.history.round;
  renderRounds(); updateControls();
}
