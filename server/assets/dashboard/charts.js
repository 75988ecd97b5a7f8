// uPlot charts of the dashboard: the volume history (linear or log) and
// the certificate's flight: paths in two planes and channels against time
// with their limits (dashed) and the aero/powered phase boundary.
//
// uPlot is loaded as a classic script (window.uPlot) before the modules.

import { tickLabel } from './util.js';

const uPlot = window.uPlot;

export const COLORS = {
  line: '#2f6db5',
  line2: '#8a5cc2',
  limit: '#c0392b',
  initial: '#d9480f',
  text: '#4a5563',
  grid: '#e5e8ee',
};

const FONT = '11px system-ui, -apple-system, "Segoe UI", Roboto, sans-serif';
const LABEL_FONT = '600 11px system-ui, -apple-system, "Segoe UI", Roboto, sans-serif';

/** Width of a y axis from its tick labels (uPlot passes them formatted). */
function ySize(u, values) {
  const n = Math.max(1, ...(values || []).map((v) => String(v ?? '').length));
  return Math.ceil(n * 6.4) + 14;
}

/** A y range that never collapses on a constant series, padded 6%. */
export function yRange(u, lo, hi) {
  if (lo === null || hi === null || !Number.isFinite(lo) || !Number.isFinite(hi)) return [0, 1];
  const mag = Math.max(Math.abs(lo), Math.abs(hi));
  if (hi - lo < mag * 0.02 || hi === lo) {
    const c = (lo + hi) / 2;
    const h = Math.max(mag * 0.02, (hi - lo) / 2, 1e-6);
    lo = c - h;
    hi = c + h;
  }
  const pad = (hi - lo) * 0.06;
  return [lo - pad, hi + pad];
}

function axis(label, extra = {}) {
  return {
    label,
    stroke: COLORS.text,
    font: FONT,
    labelFont: LABEL_FONT,
    labelSize: 15,
    labelGap: 0,
    grid: { stroke: COLORS.grid, width: 1 },
    ticks: { stroke: '#c5cbd5', width: 1, size: 4 },
    values: (u, vals) => {
      const step = vals.length > 1 ? Math.abs(vals[1] - vals[0]) : Math.abs(vals[0]) || 1;
      return vals.map((v) => (v === null ? '' : tickLabel(v, step)));
    },
    ...extra,
  };
}

/** Creates a chart that follows its container's width. */
function make(container, opts, data) {
  const width = Math.max(220, Math.floor(container.clientWidth || 400));
  const u = new uPlot({ width, ...opts }, data, container);
  const ro = new ResizeObserver(() => {
    const w = Math.floor(container.clientWidth);
    if (w > 0 && Math.abs(w - u.width) > 1) u.setSize({ width: w, height: u.height });
  });
  ro.observe(container);
  u.__ro = ro;
  return u;
}

export function destroy(u) {
  if (!u) return;
  u.__ro?.disconnect();
  u.destroy();
}

// ---------------------------------------------------------------- volume

/** The volume history chart; `setData` keeps the raw series, `setLog` rebuilds. */
export class VolumeChart {
  constructor(container) {
    this.container = container;
    this.x = [];
    this.y = [];
    this.log = false;
    this.u = null;
    this.build();
  }

  data() {
    const y = this.log ? this.y.map((v) => (v > 0 ? v : null)) : this.y;
    return [this.x, y];
  }

  build() {
    destroy(this.u);
    this.container.replaceChildren();
    const log = this.log;
    this.u = make(this.container, {
      height: 230,
      scales: { x: { time: false }, y: log ? { distr: 3, log: 10 } : { range: (u, lo, hi) => [0, hi > 0 ? hi * 1.05 : 1] } },
      axes: [
        axis('tasks finished', { size: 30 }),
        axis('volume [m³]', {
          size: ySize,
          values: (u, vals) => vals.map((v) => (v === null ? '' : v === 0 ? '0' : v.toExponential(log ? 0 : 1).replace('e+', 'e'))),
        }),
      ],
      series: [
        { label: 'tasks', value: (u, v) => (v === null ? '—' : String(v)) },
        {
          label: 'hull volume',
          stroke: COLORS.line,
          width: 1.6,
          fill: log ? undefined : 'rgba(47,109,181,0.08)',
          points: { show: false },
          value: (u, v) => (v === null || v === undefined ? '—' : `${v.toExponential(2)} m³`),
        },
      ],
      cursor: { drag: { x: true, y: false } },
      legend: { live: true },
    }, this.data());
  }

  setData(x, y) {
    this.x = x;
    this.y = y;
    this.u.setData(this.data());
  }

  append(x, y) {
    if (this.x.length && x <= this.x[this.x.length - 1]) {
      // Same task count again: the newer volume wins.
      if (x === this.x[this.x.length - 1]) this.y[this.y.length - 1] = y;
      else return;
    } else {
      this.x.push(x);
      this.y.push(y);
    }
    this.u.setData(this.data());
  }

  setLog(log) {
    if (log === this.log) return;
    this.log = log;
    this.build();
  }

  destroy() { destroy(this.u); }
}

// ---------------------------------------------------------------- certificate

/** Draws the aero phase's shading and the boundary, under the series. */
function phasePlugin(tBoundary) {
  return {
    hooks: {
      drawAxes: [(u) => {
        if (tBoundary === null || tBoundary === undefined) return;
        const x = u.valToPos(tBoundary, 'x', true);
        const { left, top, width, height } = u.bbox;
        if (!(x >= left && x <= left + width)) return;
        const r = uPlot.pxRatio;
        const ctx = u.ctx;
        ctx.save();
        ctx.fillStyle = 'rgba(110, 124, 150, 0.07)';
        ctx.fillRect(left, top, x - left, height);
        ctx.strokeStyle = '#7d8696';
        ctx.lineWidth = r;
        ctx.setLineDash([4 * r, 3 * r]);
        ctx.beginPath();
        ctx.moveTo(x, top);
        ctx.lineTo(x, top + height);
        ctx.stroke();
        ctx.setLineDash([]);
        ctx.font = `${10 * r}px system-ui, sans-serif`;
        ctx.textBaseline = 'top';
        const label = (text, align) => {
          const w = ctx.measureText(text).width;
          const x0 = align === 'right' ? x - 4 * r - w : x + 4 * r;
          ctx.fillStyle = 'rgba(255, 255, 255, 0.85)';
          ctx.fillRect(x0 - 2 * r, top + 2 * r, w + 4 * r, 12 * r);
          ctx.fillStyle = '#6b7484';
          ctx.textAlign = 'left';
          ctx.fillText(text, x0, top + 3 * r);
        };
        label('aero', 'right');
        label('powered', 'left');
        ctx.restore();
      }],
    },
  };
}

/**
 * A channel (or several) against time.
 * @param {HTMLElement} container
 * @param {{t:number[], series:{label:string, values:(number|null)[], color?:string}[],
 *          limits?:{value:number, bound:string}[], unit:string, tPhase:number|null, sync?:string}} spec
 */
export function timeChart(container, spec) {
  const { t, unit } = spec;
  const series = [{ label: 't [s]', value: (u, v) => (v === null ? '—' : v.toFixed(2)) }];
  const data = [t];
  const palette = [COLORS.line, COLORS.line2, '#2f9e44', '#e67700'];
  const fmt = (v) => (v === null || v === undefined ? '—' : Math.abs(v) >= 1e5 || (Math.abs(v) < 1e-3 && v !== 0) ? v.toExponential(3) : String(Number(v.toPrecision(5))));
  spec.series.forEach((s, i) => {
    series.push({
      label: s.label,
      stroke: s.color || palette[i % palette.length],
      width: 1.6,
      points: { show: false },
      spanGaps: false,
      value: (u, v) => fmt(v),
    });
    data.push(s.values);
  });
  for (const lim of spec.limits || []) {
    series.push({
      label: `${lim.bound === 'lower' ? 'lower' : 'upper'} limit`,
      stroke: COLORS.limit,
      width: 1.2,
      dash: [6, 4],
      points: { show: false },
      value: () => fmt(lim.value),
    });
    data.push(t.map(() => lim.value));
  }
  return make(container, {
    height: spec.height || 170,
    scales: { x: { time: false }, y: { range: yRange } },
    axes: [axis('t [s]', { size: 30 }), axis(unit ? `[${unit}]` : '', { size: ySize })],
    series,
    plugins: [phasePlugin(spec.tPhase)],
    cursor: { sync: spec.sync ? { key: spec.sync } : undefined, drag: { x: true, y: false } },
    legend: { live: true },
  }, data);
}

/**
 * A path in a plane (x and y not sorted): uPlot's facet mode, the
 * ignition point marked.
 */
export function pathChart(container, spec) {
  const { xs, ys, mark } = spec;
  const facets = [{ scale: 'x', auto: true }, { scale: 'y', auto: true }];
  const markPlugin = {
    hooks: {
      draw: [(u) => {
        const r = uPlot.pxRatio;
        const ctx = u.ctx;
        ctx.save();
        ctx.textAlign = 'left';
        const dot = (x, y, color, size, label) => {
          const px = u.valToPos(x, 'x', true), py = u.valToPos(y, 'y', true);
          ctx.fillStyle = color;
          ctx.beginPath();
          ctx.moveTo(px, py - size * r);
          ctx.lineTo(px + size * r, py);
          ctx.lineTo(px, py + size * r);
          ctx.lineTo(px - size * r, py);
          ctx.closePath();
          ctx.fill();
          if (label) {
            ctx.font = `${10 * r}px system-ui, sans-serif`;
            ctx.fillStyle = '#5b6474';
            ctx.textBaseline = 'middle';
            ctx.fillText(label, px + (size + 3) * r, py);
          }
        };
        if (mark) dot(mark[0], mark[1], COLORS.initial, 5, 'ignition');
        if (xs.length) {
          const px = u.valToPos(xs[0], 'x', true), py = u.valToPos(ys[0], 'y', true);
          ctx.fillStyle = COLORS.line;
          ctx.beginPath();
          ctx.arc(px, py, 3 * r, 0, 2 * Math.PI);
          ctx.fill();
          ctx.font = `${10 * r}px system-ui, sans-serif`;
          ctx.fillStyle = '#5b6474';
          ctx.textBaseline = 'middle';
          ctx.fillText('start', px + 6 * r, py);
          const ex = u.valToPos(xs[xs.length - 1], 'x', true), ey = u.valToPos(ys[ys.length - 1], 'y', true);
          ctx.strokeStyle = '#1f2630';
          ctx.lineWidth = 1.5 * r;
          ctx.beginPath();
          ctx.arc(ex, ey, 4 * r, 0, 2 * Math.PI);
          ctx.stroke();
          ctx.fillText('end', ex + 7 * r, ey);
        }
        ctx.restore();
      }],
    },
  };
  const pad = (lo, hi) => {
    const d = (hi - lo) || Math.abs(hi) || 1;
    return [lo - d * 0.06, hi + d * 0.06];
  };
  return make(container, {
    mode: 2,
    height: spec.height || 220,
    scales: {
      x: { time: false, auto: true, range: (u, lo, hi) => pad(Math.min(lo, ...(spec.include || []).map((p) => p[0])), Math.max(hi, ...(spec.include || []).map((p) => p[0]))) },
      y: { auto: true, range: (u, lo, hi) => pad(Math.min(lo, ...(spec.include || []).map((p) => p[1])), Math.max(hi, ...(spec.include || []).map((p) => p[1]))) },
    },
    axes: [axis(spec.xLabel, { size: 30 }), axis(spec.yLabel, { size: ySize })],
    series: [
      {},
      { label: spec.label || 'path', stroke: COLORS.line, width: 1.6, facets, paths: uPlot.paths.linear(), points: { show: false } },
    ],
    legend: { show: false },
    cursor: { show: false },
    plugins: [markPlugin],
  }, [null, [xs, ys]]);
}
