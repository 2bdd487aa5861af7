// The user-study page: describe -> rank two blinded sets -> feedback on L2R -> rate finals.
import { play } from "/static/viewer.js";

const $ = s => document.querySelector(s);
let trial = null, info = null, taskIndex = 0;

async function api(method, url, body) {
  const opts = { method, headers: {} };
  if (body !== undefined) { opts.headers["Content-Type"] = "application/json"; opts.body = JSON.stringify(body); }
  const r = await fetch(url, opts);
  let data = null;
  try { data = await r.json(); } catch { /* not JSON */ }
  if (!r.ok) throw new Error((data && data.error) || `HTTP ${r.status}`);
  return data;
}

async function step(text, fn) {
  $("#error").hidden = true;
  $("#progress").hidden = false; $("#progress-text").textContent = text;
  try { await fn(); } catch (e) { $("#error").textContent = e.message; $("#error").hidden = false; }
  finally { $("#progress").hidden = true; }
}

function show(id) {
  for (const s of ["#start", "#rank", "#feedback", "#rate", "#done"]) $(s).hidden = s !== id;
}

function placeSelect(n, name) {
  const sel = document.createElement("select");
  sel.name = name; sel.setAttribute("aria-label", name);
  for (let i = 1; i <= n; i++) sel.append(new Option(String(i), String(i)));
  return sel;
}

async function renderSets() {
  const box = $("#sets"); box.innerHTML = "";
  for (const set of trial.sets) {
    const h = document.createElement("h3"); h.textContent = `Set ${set.set}`;
    const ol = document.createElement("ol"); ol.className = "cards"; ol.dataset.set = String(set.set);
    set.candidates.forEach((c, i) => {
      const li = document.createElement("li"); li.className = "card"; li.dataset.id = c.id;
      li.innerHTML = `<div class="card-head"><span class="label">${c.label}</span></div>
        <canvas class="viewer" width="300" height="200"></canvas>
        <label class="row">Place </label>`;
      const sel = placeSelect(set.candidates.length, `Set ${set.set} candidate ${c.label} place`);
      sel.value = String(i + 1);
      li.querySelector("label").append(sel);
      ol.append(li);
    });
    box.append(h, ol);
    await Promise.all(set.candidates.map(c => play(ol.querySelector(`[data-id="${c.id}"] canvas`), c.poses_url)));
  }
}

function orderOf(ol) {
  const byPlace = new Map();
  for (const li of ol.querySelectorAll(".card")) {
    const p = Number(li.querySelector("select").value);
    if (!byPlace.has(p)) byPlace.set(p, []);
    byPlace.get(p).push(li.dataset.id);
  }
  return [...byPlace.keys()].sort((a, b) => a - b).map(k => byPlace.get(k));
}

async function begin(ev) {
  ev.preventDefault();
  await step("Simulating the candidates", async () => {
    trial = await api("POST", "/api/study/trials", { participant: $("#participant").value, description: $("#description").value });
    show("#rank");
    await renderSets();
  });
}

async function submitRankings() {
  await step("Learning from your rankings", async () => {
    for (const ol of document.querySelectorAll("#sets ol")) {
      await api("POST", `/api/study/trials/${trial.trial_id}/sets/${ol.dataset.set}/ranking`, { order: orderOf(ol) });
    }
    show("#feedback");
    await play($("#l2r-canvas"), trial.l2r.poses_url);
  });
}

async function sendFeedback(ev) {
  ev.preventDefault();
  await step("Revising the behaviour", async () => {
    await api("POST", `/api/study/trials/${trial.trial_id}/feedback`, { text: $("#feedback-text").value });
    const finals = await api("GET", `/api/study/trials/${trial.trial_id}/finals`);
    $("#rate-description").textContent = `"${finals.description}"`;
    const ol = $("#finals"); ol.innerHTML = "";
    for (const b of finals.behaviours) {
      const li = document.createElement("li"); li.className = "card"; li.dataset.label = b.label;
      const radios = [1, 2, 3, 4, 5, 6, 7].map(v => `<label><input type="radio" name="rate-${b.label}" value="${v}" required>${v}</label>`).join(" ");
      li.innerHTML = `<div class="card-head"><span class="label">${b.label}</span></div>
        <canvas class="viewer" width="300" height="200"></canvas>
        <fieldset><legend>Match (1-7)</legend>${radios}</fieldset>
        <label><input type="radio" name="best" value="${b.label}" required> the best of the four</label>`;
      ol.append(li);
    }
    show("#rate");
    await Promise.all(finals.behaviours.map(b => play(ol.querySelector(`[data-label="${b.label}"] canvas`), b.poses_url)));
  });
}

async function rate(ev) {
  ev.preventDefault();
  const form = new FormData($("#rate-form"));
  const ratings = {};
  for (const li of document.querySelectorAll("#finals .card")) ratings[li.dataset.label] = Number(form.get(`rate-${li.dataset.label}`));
  await step("Saving", async () => {
    await api("POST", `/api/study/trials/${trial.trial_id}/ratings`, { ratings, best: form.get("best") });
    show("#done");
  });
}

function nextTask() {
  $("#description").value = info.tasks.length ? info.tasks[taskIndex++ % info.tasks.length] : "";
  $("#description").readOnly = info.tasks.length > 0;
  $("#feedback-text").value = "";
  show("#start");
}

async function init() {
  info = await api("GET", "/api/study");
  $("#title").textContent = info.title;
  $("#start-form").addEventListener("submit", begin);
  $("#submit-rankings").addEventListener("click", submitRankings);
  $("#feedback-form").addEventListener("submit", sendFeedback);
  $("#rate-form").addEventListener("submit", rate);
  $("#again").addEventListener("click", nextTask);
  nextTask();
}

init();
