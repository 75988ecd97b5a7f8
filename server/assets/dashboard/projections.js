// The hull's three projections as small SVG plots at equal scale: the
// outline (2-D convex hull of the projected vertices), the vertices
// coloured by pid, the initial point and the pad.

import { svg, clear, hull2d, niceTicks, tickLabel, viridisCss, includesOrigin } from './util.js';

export const PLANES = [
  { id: 'proj-nw', title: 'top view: north – west', axes: [0, 1], labels: ['North [m]', 'West [m]'] },
  { id: 'proj-nu', title: 'side view: north – up', axes: [0, 2], labels: ['North [m]', 'Up [m]'] },
  { id: 'proj-wu', title: 'side view: west – up', axes: [1, 2], labels: ['West [m]', 'Up [m]'] },
];

const W = 300, H = 230;
const M = { left: 52, right: 10, top: 10, bottom: 38 };

/**
 * Draws one projection into `node` (an <svg>).
 * @param {SVGElement} node
 * @param {object} plane one of PLANES
 * @param {{vertices: {pid:number, point:number[]}[], maxPid: number, initial?: number[], selected?: number|null, onSelect?: Function}} data
 */
export function drawProjection(node, plane, data) {
  const [a, b] = plane.axes;
  clear(node);
  node.setAttribute('viewBox', `0 0 ${W} ${H}`);
  node.setAttribute('role', 'img');
  node.setAttribute('aria-label', `${plane.title} of the hull`);
  const pts = data.vertices.map((v) => [v.point[a], v.point[b], v.pid]);
  const all = pts.map((p) => [p[0], p[1]]);
  if (data.initial) all.push([data.initial[a], data.initial[b]]);
  const withPad = includesOrigin(all, [0, 1]);
  if (withPad || !all.length) all.push([0, 0]);
  let x0 = Math.min(...all.map((p) => p[0])), x1 = Math.max(...all.map((p) => p[0]));
  let y0 = Math.min(...all.map((p) => p[1])), y1 = Math.max(...all.map((p) => p[1]));
  // Equal scale on both axes: widen the narrower range around its centre.
  const pw = W - M.left - M.right, ph = H - M.top - M.bottom;
  let sx = Math.max(x1 - x0, 1), sy = Math.max(y1 - y0, 1);
  const scale = Math.max(sx / pw, sy / ph) * 1.08;
  const cx = (x0 + x1) / 2, cy = (y0 + y1) / 2;
  x0 = cx - scale * pw / 2; x1 = cx + scale * pw / 2;
  y0 = cy - scale * ph / 2; y1 = cy + scale * ph / 2;
  const X = (v) => M.left + (v - x0) / scale;
  const Y = (v) => M.top + ph - (v - y0) / scale;

  const g = svg('g', { class: 'axes' });
  const tx = niceTicks(x0, x1, 4), ty = niceTicks(y0, y1, 4);
  for (const t of tx.ticks) {
    g.append(svg('line', { x1: X(t), x2: X(t), y1: M.top, y2: M.top + ph, class: 'grid' }));
    g.append(svg('text', { x: X(t), y: M.top + ph + 13, class: 'tick', 'text-anchor': 'middle' }, tickLabel(t, tx.step)));
  }
  for (const t of ty.ticks) {
    g.append(svg('line', { x1: M.left, x2: M.left + pw, y1: Y(t), y2: Y(t), class: 'grid' }));
    g.append(svg('text', { x: M.left - 4, y: Y(t) + 3.5, class: 'tick', 'text-anchor': 'end' }, tickLabel(t, ty.step)));
  }
  g.append(svg('rect', { x: M.left, y: M.top, width: pw, height: ph, class: 'frame' }));
  g.append(svg('text', { x: M.left + pw / 2, y: H - 6, class: 'axis-label', 'text-anchor': 'middle' }, plane.labels[0]));
  g.append(svg('text', {
    x: 12, y: M.top + ph / 2, class: 'axis-label', 'text-anchor': 'middle',
    transform: `rotate(-90 12 ${M.top + ph / 2})`,
  }, plane.labels[1]));
  node.append(g);

  const outline = hull2d(pts.map((p) => [p[0], p[1]]));
  if (outline.length >= 3) {
    node.append(svg('polygon', {
      points: outline.map((p) => `${X(p[0]).toFixed(1)},${Y(p[1]).toFixed(1)}`).join(' '),
      class: 'outline',
    }));
  }

  // The pad: a cross in a circle at the origin; where it is out of the
  // frame, an arrow at the frame's edge pointing to it.
  if (withPad || !pts.length) {
    const px = X(0), py = Y(0);
    node.append(svg('g', { class: 'pad' },
      svg('circle', { cx: px, cy: py, r: 5 }),
      svg('line', { x1: px - 3, x2: px + 3, y1: py, y2: py }),
      svg('line', { x1: px, x2: px, y1: py - 3, y2: py + 3 }),
      svg('title', {}, 'pad (origin)')));
  } else {
    const cxp = M.left + pw / 2, cyp = M.top + ph / 2;
    const dx = X(0) - cxp, dy = Y(0) - cyp;
    const t = Math.min((pw / 2 - 8) / Math.abs(dx || 1e-9), (ph / 2 - 8) / Math.abs(dy || 1e-9));
    const ex = cxp + dx * t, ey = cyp + dy * t;
    const ang = Math.atan2(dy, dx) * 180 / Math.PI;
    const dist = Math.hypot(cx, cy); // from the frame's centre
    node.append(svg('g', { class: 'pad pad-far', transform: `translate(${ex.toFixed(1)} ${ey.toFixed(1)})` },
      svg('path', { d: 'M6 0 L-4 -4 L-4 4 Z', transform: `rotate(${ang.toFixed(1)})` }),
      svg('text', { x: dx > 0 ? -8 : 8, y: dy > 0 ? -6 : 12, 'text-anchor': dx > 0 ? 'end' : 'start', class: 'tick' },
        `pad ${(dist / 1000).toFixed(1)} km`),
      svg('title', {}, 'the pad (origin) is out of this frame, this way')));
  }

  const dots = svg('g', { class: 'dots' });
  const denom = Math.max(1, data.maxPid);
  const ordered = pts.slice().sort((p, q) => p[2] - q[2]);
  for (const [u, v, pid] of ordered) {
    const c = svg('circle', {
      cx: X(u).toFixed(1), cy: Y(v).toFixed(1), r: 2.6, fill: viridisCss(pid / denom),
      class: 'vertex', dataset: { pid },
    }, svg('title', {}, `pid ${pid}`));
    dots.append(c);
  }
  node.append(dots);
  dots.addEventListener('click', (e) => {
    const pid = e.target?.dataset?.pid;
    if (pid !== undefined) data.onSelect?.(Number(pid));
  });

  const p0 = data.initial;
  if (p0) {
    const x = X(p0[a]), y = Y(p0[b]);
    node.append(svg('path', { d: `M${x} ${y - 5} L${x + 5} ${y} L${x} ${y + 5} L${x - 5} ${y} Z`, class: 'initial' },
      svg('title', {}, 'initial point (pid 0)')));
  }
  const sel = data.vertices.find((v) => v.pid === data.selected);
  if (sel) {
    node.append(svg('circle', { cx: X(sel.point[a]), cy: Y(sel.point[b]), r: 6, class: 'selected' }));
  }
}
