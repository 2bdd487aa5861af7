// The behaviour library: listing, renaming, deleting, copying.
import { api } from "/static/api.js";
import { play } from "/static/viewer.js";
import { OWNED_KEY, state } from "/static/page/state.js";
import { $, el, load, keep, showError, clearErrors } from "/static/page/dom.js";
import { say } from "/static/page/progress.js";

// Who may change an entry: the session it was saved from (its id is the key). This browser
// knows the entries it saved, and the server lists those of the session on screen.
export function editableKeys() {
  const keys = { ...load(OWNED_KEY, {}) };
  if (state.history && state.history.saved) for (const id of state.history.saved) keys[id] = state.history.session_id;
  return keys;
}

// focus: "rename:ID" (its Rename button), "play:ID" (its Play button), or "heading".
export async function refreshLibrary(highlight, focus) {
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
        await play($("#library-canvas"), b.poses_url);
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

export function renameForm(li, b, session) {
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

export function deleteConfirm(li, b, session) {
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

export async function copy(text) {
  try { await navigator.clipboard.writeText(text); say("#copy-note", "Copied."); } catch {
    const range = document.createRange(); range.selectNodeContents($("#robot-shell"));
    getSelection().removeAllRanges(); getSelection().addRange(range);
    say("#copy-note", "Selected: press Ctrl+C (or ⌘C) to copy.");
  }
}
