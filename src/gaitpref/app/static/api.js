// The JSON API, and its streamed form for the requests that simulate: with
// `Accept: application/x-ndjson` the server answers with one JSON object per line as the work
// goes ("progress", "learned", "preview"), then "done" with the usual answer or "error".
export class ApiError extends Error {
  constructor(status, message, data) { super(message); this.status = status; this.data = data || {}; }
}

async function failure(resp) {
  let data = null;
  try { data = await resp.json(); } catch { /* not JSON */ }
  return new ApiError(resp.status, (data && data.error) || `HTTP ${resp.status}`, data);
}

async function send(method, url, body, accept) {
  const opts = { method, headers: { Accept: accept } };
  if (body !== undefined) { opts.headers["Content-Type"] = "application/json"; opts.body = JSON.stringify(body); }
  try { return await fetch(url, opts); } catch (e) { throw new ApiError(0, `the server did not answer (${e.message})`); }
}

export async function api(method, url, body) {
  const resp = await send(method, url, body, "application/json");
  if (!resp.ok) throw await failure(resp);
  return resp.json();
}

// POST `body` to `url`; onEvent(event) for each event before the answer, which is returned.
export async function stream(url, body, onEvent) {
  const resp = await send("POST", url, body, "application/x-ndjson, application/json");
  if (!resp.ok) throw await failure(resp);
  if (!(resp.headers.get("content-type") || "").includes("ndjson")) return resp.json();
  const reader = resp.body.pipeThrough(new TextDecoderStream()).getReader();
  let buffer = "";
  for (;;) {
    let chunk;
    try { chunk = await reader.read(); } catch (e) { throw new ApiError(0, `the connection to the server broke (${e.message})`); }
    if (chunk.done) break;
    buffer += chunk.value;
    let end;
    while ((end = buffer.indexOf("\n")) >= 0) {
      const line = buffer.slice(0, end).trim();
      buffer = buffer.slice(end + 1);
      if (!line) continue;
      const event = JSON.parse(line);
      if (event.event === "done") return event.body;
      if (event.event === "error") throw new ApiError(event.status, event.error);
      onEvent(event);
    }
  }
  throw new ApiError(0, "the server stopped before it finished; reload to see what it kept");
}
