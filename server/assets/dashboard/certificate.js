// The certificate panel: the re-integrated flight of one hull vertex
// (GET .../points/{pid}/profile), or, where the server has no profile
// route, what the stored trajectory itself gives.

import { api, ApiError } from './api.js';
import { el, clear } from './util.js';
import { timeChart, pathChart, destroy } from './charts.js';

// The profile route answered 404 once: use the trajectory from then on.
let profileMissing = false;

const CHANNEL_NAMES = {
  mass: 'mass',
  alpha_weighted: 'angle of attack (weighted)',
  alpha: 'angle of attack',
  omega: 'angular rate',
  q: 'dynamic pressure q',
  q_alpha: 'q·α',
  fin_stall_ratio: 'fin commands / no-stall bound',
  fin_box: 'fin commands',
  throttle: 'throttle',
  gimbal: 'gimbal angle',
  glideslope: 'glideslope',
  thrust: 'thrust',
  thrust_min: 'thrust',
  thrust_max: 'thrust',
  divert: 'divert acceleration',
  divert_max: 'divert acceleration',
  divert_accel: 'divert acceleration',
  pointing: 'thrust pointing',
};

function channelTitle(name) {
  return CHANNEL_NAMES[name] || name.replace(/_/g, ' ');
}

export class CertificatePanel {
  /** @param {HTMLElement} section the <section id="certificate"> */
  constructor(section, jobId) {
    this.section = section;
    this.jobId = jobId;
    this.charts = [];
    this.token = 0;
    this.title = section.querySelector('#cert-title');
    this.note = section.querySelector('#cert-note');
    this.grid = section.querySelector('#cert-charts');
  }

  clearCharts() {
    for (const u of this.charts) destroy(u);
    this.charts = [];
    clear(this.grid);
  }

  /** Loads and draws the certificate of `vertex` ({pid, point}). */
  async load(vertex) {
    const token = ++this.token;
    const { pid } = vertex;
    const s = this.section;
    s.dataset.pid = String(pid);
    s.dataset.loaded = 'false';
    s.setAttribute('aria-busy', 'true');
    this.title.textContent = `point ${pid} · loading…`;
    this.note.textContent = '';
    const base = `/v1/jobs/${encodeURIComponent(this.jobId)}/points/${pid}`;
    let flight = null;
    let source = 'profile';
    let note = '';
    try {
      let profileError = null;
      if (!profileMissing) {
        try {
          flight = await api(`${base}/profile`);
          if (!flight.channels?.length) {
            // The model reports no path quantities: chart what the
            // certificate's nodes give (mass, thrust) beside the flight.
            try {
              const nodes = fromTrajectory(await api(`${base}/trajectory`));
              flight.extraChannels = { t: nodes.t, tPhase: phaseTime(nodes), channels: nodes.channels };
              note = 'This model reports no path constraints; mass and controls are shown at the certificate\'s nodes.';
            } catch { /* the flight alone */ }
          }
        } catch (e) {
          if (!(e instanceof ApiError)) throw e;
          profileError = e;
        }
      }
      if (!flight) {
        const traj = await api(`${base}/trajectory`);
        // The point exists: a 404 of its profile means the route is missing.
        if (profileError?.status === 404) profileMissing = true;
        flight = fromTrajectory(traj);
        source = 'trajectory';
        note = profileMissing || !profileError
          ? 'Profile unavailable on this server: showing the certificate\'s nodes (position, speed, mass, thrust) without the re-integrated path constraints.'
          : `Profile unavailable (${profileError.message}): showing the certificate's nodes.`;
      }
    } catch (e) {
      if (token !== this.token) return;
      this.clearCharts();
      this.title.textContent = `point ${pid}`;
      this.note.textContent = `Could not load the certificate: ${e.message || e}`;
      this.note.classList.add('error');
      s.removeAttribute('aria-busy');
      return;
    }
    if (token !== this.token) return;
    this.note.classList.remove('error');
    this.draw(vertex, flight, source);
    this.note.textContent = note;
    s.dataset.source = source;
    s.dataset.loaded = 'true';
    s.removeAttribute('aria-busy');
  }

  draw(vertex, f, source) {
    this.clearCharts();
    const model = f.model || '';
    const miss = Number.isFinite(f.landing_miss_m) ? ` · lands ${f.landing_miss_m < 0.01 ? f.landing_miss_m.toExponential(1) : f.landing_miss_m.toFixed(2)} m from the pad` : '';
    this.title.textContent = `point ${vertex.pid}${model ? ` · ${model}` : ''} · ${f.t.length} samples · from the ${source}${miss}`;
    const tPhase = phaseTime(f);
    const n = f.position.map((p) => p[0]);
    const w = f.position.map((p) => p[1]);
    const up = f.position.map((p) => p[2]);
    const dist = f.position.map((p) => Math.hypot(p[0], p[1]));
    const ip = vertex.point;

    const figure = (key, title, sub) => {
      const plot = el('div', { class: 'plot' });
      const fig = el('figure', { class: 'chart', dataset: { chart: key } },
        el('figcaption', {}, title, sub ? el('span', { class: 'sub' }, sub) : null), plot);
      this.grid.append(fig);
      return plot;
    };
    this.charts.push(pathChart(figure('ground-track', 'ground track', 'north vs west, pad at 0'), {
      xs: n, ys: w, xLabel: 'North [m]', yLabel: 'West [m]', mark: ip ? [ip[0], ip[1]] : null, include: [[0, 0]],
    }));
    this.charts.push(pathChart(figure('descent', 'descent', 'up vs horizontal distance to the pad'), {
      xs: dist, ys: up, xLabel: 'horizontal distance [m]', yLabel: 'Up [m]',
      mark: ip ? [Math.hypot(ip[0], ip[1]), ip[2]] : null, include: [[0, 0]],
    }));
    const sync = `cert-${this.jobId}`;
    this.charts.push(timeChart(figure('altitude', 'altitude', 'up [m]'), {
      t: f.t, unit: 'm', tPhase, sync, series: [{ label: 'up', values: up }],
    }));
    this.charts.push(timeChart(figure('speed', 'speed', '[m/s]'), {
      t: f.t, unit: 'm/s', tPhase, sync, series: [{ label: 'speed', values: f.speed }],
    }));
    for (const g of groupChannels(f.channels || [])) {
      const plot = figure(`channel-${g.key}`, g.title, g.unit ? `[${g.unit}]` : '');
      this.charts.push(timeChart(plot, {
        t: f.t, unit: g.unit, tPhase, sync, series: g.series, limits: g.limits,
      }));
    }
    const extra = f.extraChannels;
    for (const g of extra ? groupChannels(extra.channels) : []) {
      const plot = figure(`channel-${g.key}`, g.title, `${g.unit ? `[${g.unit}] ` : ''}at the nodes`);
      this.charts.push(timeChart(plot, {
        t: extra.t, unit: g.unit, tPhase: extra.tPhase, sync, series: g.series, limits: g.limits,
      }));
    }
  }

  destroy() {
    this.token++;
    this.clearCharts();
  }
}

/** Time of the first powered sample (the ignition), or null. */
function phaseTime(f) {
  const k0 = f.phase ? f.phase.indexOf('powered') : -1;
  return k0 > 0 ? f.t[k0] : null;
}

/**
 * Channels into charts: a `X_min` / `X_max` pair with the same values
 * (the throttle with its two bounds) is one chart with both limits.
 */
export function groupChannels(channels) {
  const groups = [];
  const unitOf = (c) => (c.unit === '-' || c.unit === '1' ? '' : c.unit || '');
  const byBase = new Map();
  for (const c of channels) {
    const values = (c.values || []).map((v) => (v === null || v === undefined || !Number.isFinite(v) ? null : v));
    const m = /^(.*)_(min|max)$/.exec(c.name);
    const limit = Number.isFinite(c.limit) ? [{ value: c.limit, bound: c.bound || 'upper' }] : [];
    if (m) {
      const base = m[1];
      const g = byBase.get(base);
      if (g && g.unit === unitOf(c)) {
        const same = g.series[0].values.length === values.length && g.series[0].values.every((v, i) => v === values[i]);
        if (!same) g.series.push({ label: c.name, values });
        g.limits.push(...limit);
        continue;
      }
      const ng = { key: base, title: channelTitle(base), unit: unitOf(c), series: [{ label: base, values }], limits: limit };
      byBase.set(base, ng);
      groups.push(ng);
      continue;
    }
    groups.push({ key: c.name, title: channelTitle(c.name), unit: unitOf(c), series: [{ label: c.name, values }], limits: limit });
  }
  return groups;
}

/** What a stored trajectory (ignition-trajectory/1) gives without re-integration. */
export function fromTrajectory(traj) {
  const nodes = traj.t.length;
  const mid = (nodes - 1) / 2;
  const states = traj.states || [];
  const thrust = traj.thrust || [];
  const lander = states[0]?.length === 7 && thrust[0]?.length === 6;
  const channels = [{ name: 'mass', unit: 'kg', limit: null, values: states.map((x) => x[0]) }];
  if (lander) {
    channels.push({
      name: 'divert', unit: 'm/s²', limit: null,
      values: thrust.map((u, k) => (k < mid ? Math.hypot(u[0], u[1], u[2]) : null)),
    });
    channels.push({
      name: 'thrust', unit: 'N', limit: null,
      values: thrust.map((u, k) => (k >= mid ? Math.hypot(u[3], u[4], u[5]) : null)),
    });
  } else if (thrust[0]?.length === 3) {
    channels.push({
      name: 'throttle', unit: '', limit: null,
      values: thrust.map((u, k) => (k >= mid ? Math.hypot(u[0], u[1], u[2]) : null)),
    });
  }
  return {
    model: lander ? 'lander3dof' : states[0]?.length === 11 ? 'booster' : '',
    t: traj.t,
    phase: traj.t.map((_, k) => (k < mid ? 'aero' : 'powered')),
    position: states.map((x) => [x[1], x[2], x[3]]),
    speed: states.map((x) => Math.hypot(x[4], x[5], x[6])),
    channels,
  };
}
