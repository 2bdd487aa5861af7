// Small DOM helpers: lookups, element building, saved settings, error boxes, scrolling.

export const $ = sel => document.querySelector(sel);
export const $$ = sel => [...document.querySelectorAll(sel)];

export function el(tag, attrs = {}, ...children) {
  const e = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs)) {
    if (k === "class") e.className = v; else if (k === "text") e.textContent = v;
    else if (k.startsWith("on")) e.addEventListener(k.slice(2), v); else e.setAttribute(k, v);
  }
  e.append(...children);
  return e;
}

export function load(key, fallback) {
  try { return JSON.parse(localStorage.getItem(key)) ?? fallback; } catch { return fallback; }
}
export function keep(key, value) { try { localStorage.setItem(key, JSON.stringify(value)); } catch { /* private mode */ } }

export function showError(sel, msg) { const box = $(sel); box.textContent = capital(msg || ""); box.hidden = !msg; }
export function clearErrors(...sels) { for (const s of sels) showError(s, ""); }

export function ensureVisible(target) {
  const r = target.getBoundingClientRect();
  if (r.top < 0 || r.bottom > window.innerHeight) target.scrollIntoView({ block: "nearest" });
}

// Scroll as little as needed to show the pressed control's note and as many of `boxes` (in
// order) as fit on the screen with it; the note always.
export function keepInView(note, ...boxes) {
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

export function capital(s) { return s ? s[0].toUpperCase() + s.slice(1) : s; }
