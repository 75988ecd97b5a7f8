// Small helpers shared by the dashboard modules: DOM building, number
// formatting, the colour map, axis ticks and the 2-D convex hull.

/** Creates an element: el('td', {class: 'num', dataset: {pid: 3}}, 'text', child). */
export function el(tag, attrs = {}, ...children) {
  const node = document.createElement(tag);
  setAttrs(node, attrs);
  append(node, children);
  return node;
}

/** The same for SVG elements. */
export function svg(tag, attrs = {}, ...children) {
  const node = document.createElementNS('http://www.w3.org/2000/svg', tag);
  setAttrs(node, attrs);
  append(node, children);
  return node;
}

function setAttrs(node, attrs) {
  for (const [k, v] of Object.entries(attrs || {})) {
    if (v === undefined || v === null || v === false) continue;
    if (k === 'dataset') Object.assign(node.dataset, v);
    else if (k === 'text') node.textContent = v;
    else if (k.startsWith('on') && typeof v === 'function') node.addEventListener(k.slice(2), v);
    else node.setAttribute(k, v === true ? '' : String(v));
  }
}

function append(node, children) {
  for (const c of children.flat()) {
    if (c === undefined || c === null || c === false) continue;
    node.append(c instanceof Node ? c : document.createTextNode(String(c)));
  }
}

export function clear(node) {
  while (node.firstChild) node.removeChild(node.firstChild);
  return node;
}

export const $ = (sel, root = document) => root.querySelector(sel);
export const $$ = (sel, root = document) => Array.from(root.querySelectorAll(sel));

export const sleep = (ms, signal) => new Promise((resolve) => {
  const t = setTimeout(resolve, ms);
  signal?.addEventListener('abort', () => { clearTimeout(t); resolve(); }, { once: true });
});

// ---------------------------------------------------------------- numbers

/** 3 significant digits, scientific: 7.56e+8. */
export function sci(v) {
  if (v === null || v === undefined || !Number.isFinite(v)) return '—';
  return v.toExponential(2);
}

/** 3 significant digits, plain where that reads well. */
export function sig3(v) {
  if (v === null || v === undefined || !Number.isFinite(v)) return '—';
  if (v === 0) return '0';
  const a = Math.abs(v);
  if (a >= 1e5 || a < 1e-3) return v.toExponential(2);
  return String(Number(v.toPrecision(3)));
}

/** A coordinate in metres, one decimal. */
export function metres(v) {
  return Number.isFinite(v) ? v.toFixed(1) : '—';
}

/** Seconds as "1 h 02 min", "3 min 05 s", "12 s". */
export function duration(s) {
  if (s === null || s === undefined || !Number.isFinite(s)) return '—';
  s = Math.max(0, Math.round(s));
  if (s < 60) return `${s} s`;
  const m = Math.floor(s / 60), r = s % 60;
  if (m < 60) return `${m} min ${String(r).padStart(2, '0')} s`;
  const h = Math.floor(m / 60);
  return `${h} h ${String(m % 60).padStart(2, '0')} min`;
}

/** Axis tick label: compact, no float noise. */
export function tickLabel(v, step) {
  if (Math.abs(v) < step * 1e-6) return '0';
  const a = Math.abs(v);
  if (a >= 1e5 || a < 1e-3) return v.toExponential(1).replace('e+', 'e');
  const decimals = Math.max(0, -Math.floor(Math.log10(step) + 1e-9));
  return v.toFixed(Math.min(decimals, 6)).replace('-', '−');
}

/** About `count` round tick values covering [lo, hi]. */
export function niceTicks(lo, hi, count = 5) {
  if (!(hi > lo)) { const d = Math.abs(lo) || 1; lo -= d * 0.5; hi += d * 0.5; }
  const raw = (hi - lo) / Math.max(1, count);
  const mag = 10 ** Math.floor(Math.log10(raw));
  const norm = raw / mag;
  const step = (norm < 1.5 ? 1 : norm < 3 ? 2 : norm < 7 ? 5 : 10) * mag;
  const start = Math.ceil(lo / step - 1e-9) * step;
  const ticks = [];
  for (let v = start; v <= hi + step * 1e-9; v += step) ticks.push(Math.abs(v) < step * 1e-9 ? 0 : v);
  return { ticks, step };
}

/** Extends [lo, hi] outward to the nearest multiples of a round step. */
export function niceRange(lo, hi, count = 5) {
  const { step } = niceTicks(lo, hi, count);
  return [Math.floor(lo / step + 1e-9) * step, Math.ceil(hi / step - 1e-9) * step, step];
}

// ---------------------------------------------------------------- colours

// Viridis (perceptually uniform), 9 stops; linear interpolation between them.
const VIRIDIS = [
  [0x44, 0x01, 0x54], [0x47, 0x2c, 0x7a], [0x3b, 0x51, 0x8b], [0x2c, 0x71, 0x8e],
  [0x21, 0x90, 0x8d], [0x27, 0xad, 0x81], [0x5c, 0xc8, 0x63], [0xaa, 0xdc, 0x32],
  [0xfd, 0xe7, 0x25],
];

/** Viridis at t in [0, 1] as [r, g, b] in 0..1. */
export function viridis(t) {
  t = Math.min(1, Math.max(0, Number.isFinite(t) ? t : 0));
  const x = t * (VIRIDIS.length - 1);
  const i = Math.min(VIRIDIS.length - 2, Math.floor(x));
  const f = x - i;
  const a = VIRIDIS[i], b = VIRIDIS[i + 1];
  return [0, 1, 2].map((k) => (a[k] + (b[k] - a[k]) * f) / 255);
}

export function viridisCss(t) {
  const [r, g, b] = viridis(t).map((c) => Math.round(c * 255));
  return `rgb(${r},${g},${b})`;
}

/** CSS linear-gradient of the colour map, left to right. */
export function viridisGradient() {
  const stops = VIRIDIS.map((c, i) => `rgb(${c.join(',')}) ${(100 * i / (VIRIDIS.length - 1)).toFixed(1)}%`);
  return `linear-gradient(to right, ${stops.join(', ')})`;
}

// ---------------------------------------------------------------- geometry

/** Convex hull of 2-D points (Andrew's monotone chain), counter-clockwise. */
export function hull2d(points) {
  const p = points.slice().sort((a, b) => a[0] - b[0] || a[1] - b[1]);
  if (p.length < 3) return p;
  const cross = (o, a, b) => (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0]);
  const lower = [];
  for (const q of p) {
    while (lower.length >= 2 && cross(lower[lower.length - 2], lower[lower.length - 1], q) <= 0) lower.pop();
    lower.push(q);
  }
  const upper = [];
  for (let i = p.length - 1; i >= 0; i--) {
    const q = p[i];
    while (upper.length >= 2 && cross(upper[upper.length - 2], upper[upper.length - 1], q) <= 0) upper.pop();
    upper.push(q);
  }
  upper.pop();
  lower.pop();
  return lower.concat(upper);
}

/** Axis-aligned bounds of 3-D points: {min: [..], max: [..]}. */
export function bounds3(points) {
  const min = [Infinity, Infinity, Infinity], max = [-Infinity, -Infinity, -Infinity];
  for (const p of points) {
    for (let k = 0; k < 3; k++) {
      if (p[k] < min[k]) min[k] = p[k];
      if (p[k] > max[k]) max[k] = p[k];
    }
  }
  return { min, max };
}

/**
 * Whether a view of `points` should stretch to take the origin (the pad)
 * in: only where it is no farther from their box than the box is large,
 * so that a hull high above the pad is not drawn as a speck.
 */
export function includesOrigin(points, axes = [0, 1, 2]) {
  if (!points.length) return true;
  let size = 0, d2 = 0;
  for (const k of axes) {
    let lo = Infinity, hi = -Infinity;
    for (const p of points) { if (p[k] < lo) lo = p[k]; if (p[k] > hi) hi = p[k]; }
    size = Math.max(size, hi - lo);
    const gap = lo > 0 ? lo : hi < 0 ? -hi : 0;
    d2 += gap * gap;
  }
  return Math.sqrt(d2) <= Math.max(size, 1e-9);
}

/** Starts `fn` at most once per `ms`; calls during the wait run once after it. */
export function throttle(fn, ms) {
  let last = 0, timer = null, pending = false;
  const run = () => {
    timer = null;
    pending = false;
    last = performance.now();
    fn();
  };
  const call = () => {
    const wait = last + ms - performance.now();
    if (wait <= 0 && !timer) run();
    else if (!timer) { pending = true; timer = setTimeout(run, Math.max(0, wait)); }
  };
  call.cancel = () => { if (timer) clearTimeout(timer); timer = null; pending = false; };
  call.pending = () => pending;
  return call;
}
