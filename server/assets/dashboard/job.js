// The job page (#/jobs/<id>): live progress, the volume history, the hull
// in 3-D and in three projections, its vertices, and the certificate of
// the selected one.

import { api, download, saveBlob, API_BASE } from './api.js';
import { el, $, sci, sig3, metres, throttle } from './util.js';
import { template, showBanner } from './ui.js';
import { JobFeed, FINISHED } from './live.js';
import { VolumeChart } from './charts.js';
import { PLANES, drawProjection } from './projections.js';
import { CertificatePanel } from './certificate.js';
import { rejectedCompact, etaText, CAUSES } from './jobs.js';

let HullView = null;

export function jobPage(view, id) {
  const page = template('tpl-job');
  view.append(page);
  const enc = encodeURIComponent(id);
  const base = `/v1/jobs/${enc}`;
  const abort = new AbortController();
  const state = {
    job: null,
    hull: null,
    vertices: [],
    selected: null,
    initial: null,
    historyLoaded: false,
    interactive: false,
  };
  delete document.body.dataset.interactiveMs;
  delete document.body.dataset.hullDrawn;
  $('#job-id', page).textContent = id;
  $('#job-id', page).title = id;
  document.title = `Ignition · job ${id.slice(0, 8)}`;

  const errorBox = $('#job-error', page);
  const showError = (msg) => { errorBox.textContent = msg || ''; errorBox.hidden = !msg; };

  // ------------------------------------------------------------ 3-D view
  let hullView = null;
  const hullEl = $('#hull3d', page);
  const hullReady = (async () => {
    try {
      if (!HullView) HullView = (await import('./hull3d.js')).HullView;
      if (abort.signal.aborted) return;
      hullView = new HullView(hullEl, { onSelect: (pid) => select(pid, 'view') });
      performance.mark('ignition:webgl');
    } catch (e) {
      hullEl.append(el('p', { class: 'notice' }, `The 3-D view could not start (${e?.message || e}); the projections and the table below still work.`));
    }
  })();

  // Made once the page is interactive: uPlot's layout is not on the critical path.
  let volume = null;
  const scaleToggle = $('#volume-scale', page);
  scaleToggle.addEventListener('change', () => {
    volume?.setLog(scaleToggle.checked);
    scaleToggle.dataset.scale = scaleToggle.checked ? 'log' : 'linear';
  });

  const cert = new CertificatePanel($('#certificate', page), id);

  // ------------------------------------------------------------ job summary
  function showJob(job) {
    const prev = state.job;
    state.job = job;
    const p = job.progress || {};
    const status = $('#job-status', page);
    status.textContent = job.status;
    status.dataset.status = job.status;
    $('#job-scenario', page).textContent = job.scenario?.name ? `· ${job.scenario.name}` : '';
    $('#job-scenario', page).title = job.scenario?.hash ? `scenario ${job.scenario.hash}` : '';
    const target = p.target || 0;
    const frac = (n) => (target ? `${(100 * Math.min(1, n / target)).toFixed(2)}%` : '0%');
    const bar = $('#job-progress', page);
    bar.querySelector('.bar-accepted').style.width = frac(p.accepted || 0);
    bar.querySelector('.bar-rejected').style.width = frac(p.rejected_total || 0);
    bar.querySelector('.bar-dead').style.width = frac(p.dead || 0);
    bar.setAttribute('aria-valuenow', target ? String(Math.round(100 * (p.done || 0) / target)) : '0');
    bar.title = `accepted ${p.accepted}, rejected ${p.rejected_total}, dead ${p.dead} of ${target}`;
    $('#job-done', page).textContent = `${p.done ?? 0} / ${target} tasks`;
    $('#job-accepted', page).textContent = String(p.accepted ?? 0);
    $('#job-rejected', page).textContent = String(p.rejected_total ?? 0);
    $('#job-dead', page).textContent = String(p.dead ?? 0);
    $('#job-queue', page).textContent = `${p.queued ?? 0} · ${p.in_flight ?? 0}`;
    $('#job-volume', page).textContent = sci(job.volume);
    $('#job-gap', page).textContent = job.gap === null || job.gap === undefined ? '—' : sig3(job.gap);
    $('#job-eta', page).textContent = etaText(job);
    $('#job-eta', page).title = job.eta ? `expected at ${new Date(job.eta).toLocaleString()}` : '';
    const s = job.settings || {};
    $('#job-settings', page).textContent = `${s.iterations} iterations · ${s.sampler} · seed ${s.seed} · ${s.max_attempts} attempts${s.target_gap ? ` · target gap ${s.target_gap}` : ''}`;
    const causes = $('#job-rejected-causes', page);
    const r = p.rejected || {};
    causes.replaceChildren(...CAUSES.map(([k, , long]) =>
      el('span', { class: r[k] ? 'cause nonzero' : 'cause', dataset: { cause: k } }, `${long} `, el('b', {}, String(r[k] || 0)))));
    causes.title = rejectedCompact(p).title;
    const msg = $('#job-message', page);
    msg.hidden = !job.message;
    msg.textContent = job.message ? `${job.status === 'failed' ? 'Failed: ' : ''}${job.message}` : '';
    $('#job-cancel', page).hidden = FINISHED.has(job.status);

    // The volume history grows with each accepted point.
    if (volume && state.historyLoaded && prev && (p.accepted || 0) > (prev.progress?.accepted || 0)) {
      volume.append(p.done, job.volume);
    }
  }

  // ------------------------------------------------------------ hull
  function showHull(hull, draw3d = true, projections = true) {
    if (state.hull && hull.points < state.hull.points) return; // an older answer
    state.hull = hull;
    state.vertices = (hull.vertices || []).slice().sort((a, b) => a.pid - b.pid);
    const v0 = state.vertices.find((v) => v.pid === 0);
    if (v0) state.initial = v0.point;
    $('#hull-info', page).textContent = `${hull.points} points · ${state.vertices.length} vertices · ${(hull.facets || []).length} facets · ${sci(hull.volume)} m³`;
    fillVertices();
    if (projections) drawProjections();
    if (draw3d) drawHull3d();
    if (!state.initial && hull.points > 0) loadInitial();
  }

  function drawHull3d() {
    if (!hullView || !state.hull) return;
    hullView.setHull(state.hull);
    if (hullView.drawnWithFaces) document.body.dataset.hullDrawn = 'true';
  }

  let initialAsked = false;
  async function loadInitial() {
    if (initialAsked) return;
    initialAsked = true;
    try {
      const p = await api(`${base}/points?offset=0&limit=1`, { signal: abort.signal });
      const first = p.items?.[0];
      if (first && first.pid === 0) {
        state.initial = first.point;
        hullView?.setInitialPoint(first.point);
        drawProjections();
      }
    } catch { initialAsked = false; }
  }

  function drawProjections() {
    const maxPid = Math.max(0, (state.hull?.points || 1) - 1);
    for (const plane of PLANES) {
      drawProjection($(`#${plane.id}`, page), plane, {
        vertices: state.vertices, maxPid, initial: state.initial, selected: state.selected,
        onSelect: (pid) => select(pid, 'projection'),
      });
    }
  }

  function fillVertices() {
    const tbody = $('#vertices tbody', page);
    const rows = state.vertices.map((v) => el('tr', {
      dataset: { pid: v.pid }, tabindex: '0', class: v.pid === state.selected ? 'selected' : undefined,
      'aria-selected': v.pid === state.selected ? 'true' : 'false',
    },
    el('td', { class: 'num' }, String(v.pid), v.pid === 0 ? el('span', { class: 'tag', title: 'the initial min-fuel solve' }, 'initial') : null),
    el('td', { class: 'num' }, metres(v.point[0])),
    el('td', { class: 'num' }, metres(v.point[1])),
    el('td', { class: 'num' }, metres(v.point[2]))));
    tbody.replaceChildren(...rows);
    $('#vertex-count', page).textContent = `${rows.length} vertices`;
  }

  $('#vertices tbody', page).addEventListener('click', (e) => {
    const tr = e.target.closest('tr[data-pid]');
    if (tr) select(Number(tr.dataset.pid), 'table');
  });
  $('#vertices tbody', page).addEventListener('keydown', (e) => {
    const tr = e.target.closest('tr[data-pid]');
    if (!tr) return;
    if (e.key === 'Enter' || e.key === ' ') { e.preventDefault(); select(Number(tr.dataset.pid), 'table'); }
    if (e.key === 'ArrowDown' || e.key === 'ArrowUp') {
      e.preventDefault();
      const next = e.key === 'ArrowDown' ? tr.nextElementSibling : tr.previousElementSibling;
      next?.focus();
    }
  });

  function select(pid, from) {
    const v = state.vertices.find((q) => q.pid === pid);
    if (!v) return;
    state.selected = pid;
    for (const tr of $('#vertices tbody', page).rows) {
      const on = Number(tr.dataset.pid) === pid;
      tr.classList.toggle('selected', on);
      tr.setAttribute('aria-selected', on ? 'true' : 'false');
      if (on && from !== 'table') tr.scrollIntoView({ block: 'nearest' });
    }
    hullView?.select(pid);
    drawProjections();
    const a = $('#dl-trajectory', page);
    a.href = `${API_BASE}${base}/points/${pid}/trajectory`;
    a.setAttribute('download', `ignition-job-${id}-point-${pid}.json`);
    a.removeAttribute('aria-disabled');
    a.textContent = `trajectory of point ${pid}`;
    $('#dl-trajectory-note', page).textContent = 'ignition-trajectory/1 JSON';
    cert.load(v);
  }

  // ------------------------------------------------------------ loading
  let hullBusy = false, hullAgain = false;
  async function refreshHull() {
    if (hullBusy) { hullAgain = true; return; }
    hullBusy = true;
    try {
      const hull = await api(`${base}/hull`, { signal: abort.signal });
      if (!abort.signal.aborted) showHull(hull);
    } catch (e) {
      if (e?.name !== 'AbortError') showError(`hull: ${e.message}`);
    } finally {
      hullBusy = false;
      if (hullAgain && !abort.signal.aborted) { hullAgain = false; scheduleHull(); }
    }
  }
  const scheduleHull = throttle(() => refreshHull(), 1000);

  async function loadHistory() {
    if (!volume) {
      volume = new VolumeChart($('#volume-chart', page));
      volume.setLog(scaleToggle.checked);
    }
    try {
      const h = await api(`${base}/volume-history`, { signal: abort.signal });
      if (abort.signal.aborted) return;
      const items = h.items || [];
      volume.setData(items.map((r) => r.tasks_finished), items.map((r) => r.volume));
      state.historyLoaded = true;
    } catch (e) {
      if (e?.name !== 'AbortError') $('#volume-chart', page).append(el('p', { class: 'notice small' }, `volume history: ${e.message}`));
    }
  }

  const modeText = {
    stream: 'live',
    reconnecting: 'reconnecting…',
    polling: 'polling every 2 s',
    'poll-error': 'polling: no answer',
    ended: '',
    gone: 'job deleted',
  };
  let feed = null;

  (async () => {
    try {
      const [job, hull] = await Promise.all([
        api(base, { signal: abort.signal }),
        api(`${base}/hull`, { signal: abort.signal }),
      ]);
      if (abort.signal.aborted) return;
      performance.mark('ignition:data');
      showJob(job);
      state.finishedAtLoad = FINISHED.has(job.status);
      showHull(hull, false, false); // the table first; the projections after
      await hullReady;
      // The shaders compile meanwhile (where the browser can); do not wait long.
      if (hullView) await Promise.race([hullView.ready, new Promise((r) => setTimeout(r, 400))]);
      if (abort.signal.aborted) return;
      drawHull3d();
      performance.mark('ignition:drawn');
      state.interactive = true;
      document.body.dataset.interactiveMs = String(Math.round(performance.now()));
      if (hullView?.drawnWithFaces) document.body.dataset.hullDrawn = 'true';
      setTimeout(() => { if (!abort.signal.aborted) drawProjections(); }, 0);
    } catch (e) {
      if (e?.name === 'AbortError') return;
      if (e.status === 404) {
        showError(`No job ${id} (${e.message}).`);
        page.classList.add('missing');
        return;
      }
      showError(e.message);
    }
    loadHistory();
    if (abort.signal.aborted) return;
    feed = new JobFeed(id, {
      job: (job) => showJob(job),
      hull: (h) => {
        // The stream's first hull event repeats what was just drawn.
        if (h && state.hull && h.points === state.hull.points && h.vertices === state.vertices.length) return;
        scheduleHull();
      },
      end: () => {
        if (state.finishedAtLoad) return;
        scheduleHull();
        loadHistory();
      },
      gone: () => { showError('This job was deleted.'); },
      mode: (mode, detail) => {
        const m = $('#live-mode', page);
        m.textContent = modeText[mode] ?? mode;
        m.dataset.mode = mode;
        m.title = detail || '';
        if (mode === 'poll-error') showError(detail); else if (mode === 'stream' || mode === 'polling') showError('');
      },
    });
    feed.start();
  })();

  // ------------------------------------------------------------ actions
  $('#job-cancel', page).addEventListener('click', async (e) => {
    const b = e.currentTarget;
    b.disabled = true;
    try {
      await api(`${base}/cancel`, { method: 'POST' });
      const job = await api(base);
      showJob(job);
    } catch (err) {
      if (err.status === 403) { b.hidden = true; $('#job-delete', page).hidden = true; }
      showError(err.message);
    } finally { b.disabled = false; }
  });
  $('#job-delete', page).addEventListener('click', async (e) => {
    const b = e.currentTarget;
    b.disabled = true;
    try {
      await api(base, { method: 'DELETE' });
      feed?.stop();
      showBanner(`Job ${id} deleted.`, 'info');
      location.hash = '#/jobs';
      setTimeout(() => showBanner(`Job ${id} deleted.`, 'info'), 0);
    } catch (err) {
      if (err.status === 403) { b.hidden = true; $('#job-cancel', page).hidden = true; }
      showError(err.message);
      b.disabled = false;
    }
  });

  // ------------------------------------------------------------ downloads
  const links = {
    obj: [`${base}/hull?format=obj`, `ignition-job-${id}-hull.obj`, 'text/plain'],
    hull: [`${base}/hull`, `ignition-job-${id}-hull.json`, 'application/json'],
    csv: [`${base}/points?format=csv&limit=10000`, `ignition-job-${id}-points.csv`, 'text/csv'],
    history: [`${base}/volume-history`, `ignition-job-${id}-volume-history.json`, 'application/json'],
    bundle: [`${base}/bundle`, `ignition-job-${id}.tar.gz`, undefined],
  };
  for (const [key, [path, name]] of Object.entries(links)) {
    const a = page.querySelector(`a[data-download="${key}"]`);
    a.href = API_BASE + path;
    a.setAttribute('download', name);
  }
  $('#downloads', page).addEventListener('click', async (e) => {
    const a = e.target.closest('a[data-download]');
    if (!a) return;
    e.preventDefault();
    if (a.getAttribute('aria-disabled') === 'true') return;
    const key = a.dataset.download;
    a.classList.add('busy');
    try {
      if (key === 'csv') await downloadCsv(links.csv[1]);
      else if (key === 'trajectory') await download(`${base}/points/${state.selected}/trajectory`, a.getAttribute('download'), 'application/json');
      else await download(links[key][0], links[key][1], links[key][2]);
    } catch (err) {
      showError(`download: ${err.message}`);
    } finally {
      a.classList.remove('busy');
    }
  });

  /** Every point, page by page (10,000 a page), as one CSV file. */
  async function downloadCsv(name) {
    const pageSize = 10000;
    const chunks = [];
    let total = Infinity;
    for (let offset = 0; offset < total; offset += pageSize) {
      const res = await api(`${base}/points?format=csv&offset=${offset}&limit=${pageSize}`, { as: 'response', accept: 'text/csv' });
      total = Number(res.headers.get('x-total-count') ?? 0) || 0;
      let text = await res.text();
      if (offset > 0) text = text.slice(text.indexOf('\n') + 1); // the header once
      chunks.push(text);
      if (!total) break;
    }
    saveBlob(new Blob(chunks, { type: 'text/csv' }), name);
  }

  return () => {
    abort.abort();
    feed?.stop();
    scheduleHull.cancel();
    volume?.destroy();
    cert.destroy();
    hullView?.dispose();
    document.title = 'Ignition';
  };
}
