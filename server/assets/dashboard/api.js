// The Ignition REST API as seen from the dashboard: same origin, an
// optional API key (asked for on the first 401 and kept for the browser
// session), ErrorBody errors, and the server-sent-events stream of a job
// read with fetch() so that it can carry the key.

const query = new URLSearchParams(location.search);
/** Base URL of the API: same origin, or `?api=URL` for development only. */
export const API_BASE = (query.get('api') || '').replace(/\/+$/, '');

const KEY_STORE = 'ignition.key';

export class ApiError extends Error {
  /**
   * @param {number} status HTTP status (0: no answer)
   * @param {object|null} body the ErrorBody, when the server sent one
   * @param {string} message what to show
   */
  constructor(status, body, message) {
    super(message);
    this.name = 'ApiError';
    this.status = status;
    this.body = body;
    this.fields = Array.isArray(body?.fields) ? body.fields : [];
    this.retryAfter = null;
  }
}

export function getKey() {
  try { return sessionStorage.getItem(KEY_STORE) || ''; } catch { return ''; }
}

export function setKey(key) {
  try {
    if (key) sessionStorage.setItem(KEY_STORE, key);
    else sessionStorage.removeItem(KEY_STORE);
  } catch { /* storage unavailable: the key lives as long as the page */ }
  memoryKey = key;
}

let memoryKey = '';
const currentKey = () => getKey() || memoryKey;

// ------------------------------------------------------------ the key form

let keyRequest = null;

/**
 * Shows the key form and resolves with the key the user enters. Calls
 * that meet a 401 while it is open all wait for the same answer.
 */
export function askForKey(reason) {
  if (keyRequest) return keyRequest;
  const panel = document.getElementById('key-panel');
  const form = document.getElementById('key-form');
  const input = form.elements.namedItem('key');
  const note = document.getElementById('key-error');
  note.textContent = reason || '';
  panel.hidden = false;
  input.value = '';
  setTimeout(() => input.focus(), 0);
  keyRequest = new Promise((resolve) => {
    const onSubmit = (ev) => {
      ev.preventDefault();
      const key = input.value.trim();
      if (!key) { note.textContent = 'Enter an API key.'; return; }
      form.removeEventListener('submit', onSubmit);
      setKey(key);
      panel.hidden = true;
      keyRequest = null;
      resolve(key);
    };
    form.addEventListener('submit', onSubmit);
  });
  return keyRequest;
}

function authHeaders(extra = {}) {
  const headers = { ...extra };
  const key = currentKey();
  if (key) headers.Authorization = `Bearer ${key}`;
  return headers;
}

async function errorOf(res) {
  let body = null;
  let text = '';
  try {
    text = await res.text();
    body = text ? JSON.parse(text) : null;
  } catch { body = null; }
  const message = body?.message || text.trim().slice(0, 300) || `${res.status} ${res.statusText}`;
  const err = new ApiError(res.status, body && typeof body === 'object' ? body : null, message);
  const ra = res.headers.get('retry-after');
  if (ra) err.retryAfter = Number(ra);
  return err;
}

function keyReason(hadKey) {
  return hadKey ? 'The server refused this key. Enter another one.' : 'This server needs an API key.';
}

/**
 * One API call. Resolves with the parsed JSON (or text / Blob / null for
 * 204); rejects with an ApiError carrying the ErrorBody. A 401 opens the
 * key form and the call is made again with the key entered.
 */
export async function api(path, opts = {}) {
  const { method = 'GET', json, rawJson, form, accept, as = 'json', signal } = opts;
  for (;;) {
    const hadKey = !!currentKey();
    const headers = authHeaders(accept ? { Accept: accept } : {});
    let body;
    if (rawJson !== undefined) { headers['Content-Type'] = 'application/json'; body = rawJson; }
    else if (json !== undefined) { headers['Content-Type'] = 'application/json'; body = JSON.stringify(json); }
    else if (form) body = form;
    let res;
    try {
      res = await fetch(API_BASE + path, { method, headers, body, signal, cache: 'no-store' });
    } catch (e) {
      if (e?.name === 'AbortError') throw e;
      throw new ApiError(0, null, `The server did not answer (${e?.message || e}).`);
    }
    if (res.status === 401) {
      await res.body?.cancel().catch(() => {});
      await askForKey(keyReason(hadKey));
      continue;
    }
    if (!res.ok) throw await errorOf(res);
    if (res.status === 204) return null;
    if (as === 'text') return res.text();
    if (as === 'blob') return res.blob();
    if (as === 'response') return res;
    return res.json();
  }
}

/**
 * Fetches a download with the key and saves it through a Blob URL. Used
 * for every download link, so that it works with `auth = keys` too.
 */
export async function download(path, filename, accept) {
  const blob = await api(path, { as: 'blob', accept });
  saveBlob(blob, filename);
}

export function saveBlob(blob, filename) {
  const url = URL.createObjectURL(blob);
  const a = document.createElement('a');
  a.href = url;
  a.download = filename;
  a.style.display = 'none';
  document.body.append(a);
  a.click();
  a.remove();
  setTimeout(() => URL.revokeObjectURL(url), 30000);
}

// ------------------------------------------------------------ server-sent events

export class StreamError extends Error {
  constructor(status, message) {
    super(message);
    this.name = 'StreamError';
    this.status = status;
  }
}

/**
 * Reads one text/event-stream response until the server closes it.
 * `onEvent({type, data, id})` gets each event; `onOpen()` is called once
 * the answer is 200. Resolves when the stream ends; rejects with a
 * StreamError on a non-200 answer or a dropped connection.
 */
export async function readEventStream(path, { lastEventId, signal, onEvent, onOpen }) {
  let res;
  for (;;) {
    const hadKey = !!currentKey();
    const headers = authHeaders({ Accept: 'text/event-stream' });
    if (lastEventId) headers['Last-Event-ID'] = lastEventId;
    try {
      res = await fetch(API_BASE + path, { headers, signal, cache: 'no-store' });
    } catch (e) {
      if (e?.name === 'AbortError') throw e;
      throw new StreamError(0, String(e?.message || e));
    }
    if (res.status === 401) {
      await res.body?.cancel().catch(() => {});
      await askForKey(keyReason(hadKey));
      continue;
    }
    break;
  }
  const type = res.headers.get('content-type') || '';
  if (!res.ok || !res.body || !type.includes('text/event-stream')) {
    await res.body?.cancel().catch(() => {});
    throw new StreamError(res.status, `events: ${res.status}`);
  }
  onOpen?.();
  const reader = res.body.getReader();
  const decoder = new TextDecoder();
  let buffer = '';
  let eventType = '';
  let data = [];
  let id = lastEventId || null;
  const line = (text) => {
    if (text === '') {
      if (data.length) onEvent({ type: eventType || 'message', data: data.join('\n'), id });
      eventType = '';
      data = [];
      return;
    }
    if (text[0] === ':') return; // comment (keep-alive)
    const colon = text.indexOf(':');
    const field = colon < 0 ? text : text.slice(0, colon);
    let value = colon < 0 ? '' : text.slice(colon + 1);
    if (value[0] === ' ') value = value.slice(1);
    if (field === 'event') eventType = value;
    else if (field === 'data') data.push(value);
    else if (field === 'id') { if (!value.includes('\0')) id = value; }
    // `retry` and unknown fields are ignored: reconnection has its own backoff.
  };
  try {
    for (;;) {
      const { value, done } = await reader.read();
      if (done) break;
      buffer += decoder.decode(value, { stream: true });
      let start = 0;
      for (let i = 0; i < buffer.length; i++) {
        const c = buffer[i];
        if (c !== '\n' && c !== '\r') continue;
        if (c === '\r' && i === buffer.length - 1) break; // may be half of \r\n
        line(buffer.slice(start, i));
        if (c === '\r' && buffer[i + 1] === '\n') i++;
        start = i + 1;
      }
      buffer = buffer.slice(start);
    }
  } catch (e) {
    if (e?.name === 'AbortError' || signal?.aborted) throw e;
    throw new StreamError(0, String(e?.message || e));
  }
  return { lastEventId: id };
}
