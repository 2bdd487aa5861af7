// The learned behaviour, the rounds so far side by side, and the controls' state.
import { play, stop } from "/static/viewer.js";
import { state } from "/static/page/state.js";
import { $, $$, el, capital } from "/static/page/dom.js";
import { say } from "/static/page/progress.js";
import { viewOnly } from "/static/page/ranking.js";
import { measuredText } from "/static/page/cards.js";
import { refine } from "/static/page/actions.js";

export function pct(x) { return `${Math.round(100 * x)} %`; }

export function showResultInfo(r) {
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
export function renderRobot(robot) {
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

export async function showResult(r) {
  showResultInfo(r);
  const status = $("#learned-status");
  status.dataset.state = "loading"; status.textContent = "Loading the learned behaviour…";
  await play($("#learned-canvas"), r.poses_url);
  status.dataset.state = "playing";
  status.textContent = `Playing what it learned in round ${r.round}`;
}

export function hideResult() {
  state.result = null;
  $("#learned").hidden = true;
  stop($("#learned-canvas"));
}

// ---- rounds so far: each round's learned behaviour, side by side ------------------------------
export function renderRounds() {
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
      play(canvas, r.result.poses_url);
    } else li.append(el("p", { class: "hint", text: "Not ranked yet." }));
    const link = el("a", { href: `#session=${h.session_id}&round=${r.round}`, text: `Show round ${r.round}` });
    if (r.round === state.round) link.setAttribute("aria-current", "page");
    li.append(link);
    ol.append(li);
  }
}

export function replayRounds() {
  const items = $$("#round-list li");
  state.history.rounds.forEach((r, i) => { if (r.result) play(items[i].querySelector("canvas"), r.result.poses_url); });
}

export function updateControls() {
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
