// The jobs list (#/jobs): newest first, filtered by status, refreshed
// every 5 s, with cancel and delete where the key may.

import { api } from './api.js';
import { el, $, sci, duration, sleep } from './util.js';
import { template } from './ui.js';

const PAGE = 50;
const ACTIVE = new Set(['queued', 'running']);

// Kept while the page is left and come back to.
let statusFilter = 'all';
let offset = 0;
// A 403 on cancel or delete: this key may not, so the buttons go.
let forbidden = null;

export const CAUSES = [
  ['not_converged', 'not conv.', 'not converged'],
  ['defect_too_large', 'defect', 'defect too large'],
  ['landing_miss', 'miss', 'landing miss'],
  ['path_violation', 'path', 'path violation'],
  ['numerical_failure', 'numeric', 'numerical failure'],
];

/** "miss 2 · path 1" (or "0"), with the full names in a title. */
export function rejectedCompact(progress) {
  const r = progress?.rejected || {};
  const parts = [];
  const full = [];
  for (const [k, short, long] of CAUSES) {
    const n = r[k] || 0;
    if (n) { parts.push(`${short} ${n}`); full.push(`${long}: ${n}`); }
  }
  for (const [k, n] of Object.entries(r)) {
    if (!CAUSES.some(([c]) => c === k) && n) { parts.push(`${k} ${n}`); full.push(`${k}: ${n}`); }
  }
  return { text: parts.length ? parts.join(' · ') : '0', title: full.join(', ') || 'none rejected' };
}

export function etaText(job) {
  if (!ACTIVE.has(job.status)) return '—';
  return job.eta_seconds === null || job.eta_seconds === undefined ? '…' : duration(job.eta_seconds);
}

export function jobsPage(view) {
  const page = template('tpl-jobs');
  view.append(page);
  const tbody = $('#jobs tbody', page);
  const filter = $('#status-filter', page);
  const errorBox = $('#jobs-error', page);
  const abort = new AbortController();
  let seq = 0;
  filter.value = statusFilter;

  const showError = (msg) => {
    errorBox.textContent = msg || '';
    errorBox.hidden = !msg;
  };

  async function load() {
    if (abort.signal.aborted) return;
    const my = ++seq;
    try {
      const q = new URLSearchParams({ offset: String(offset), limit: String(PAGE) });
      if (statusFilter !== 'all') q.set('status', statusFilter);
      const pageData = await api(`/v1/jobs?${q}`, { signal: abort.signal });
      if (abort.signal.aborted || my !== seq) return;
      if (offset > 0 && pageData.items.length === 0 && pageData.total > 0) {
        offset = Math.max(0, Math.floor((pageData.total - 1) / PAGE) * PAGE);
        return load();
      }
      render(pageData);
      if (!forbidden) showError('');
      $('#jobs-updated', page).textContent = `updated ${new Date().toLocaleTimeString()}`;
    } catch (e) {
      if (e?.name === 'AbortError' || my !== seq) return;
      showError(e.message);
    }
  }

  function render({ items, total }) {
    const seen = new Set();
    let prev = null;
    for (const job of items) {
      seen.add(job.id);
      let tr = tbody.querySelector(`tr[data-job-id="${CSS.escape(job.id)}"]`);
      if (!tr) tr = makeRow(job);
      updateRow(tr, job);
      // Keep the server's order (newest first).
      const want = prev ? prev.nextSibling : tbody.firstChild;
      if (tr !== want) tbody.insertBefore(tr, want);
      prev = tr;
    }
    for (const tr of Array.from(tbody.rows)) if (!seen.has(tr.dataset.jobId)) tr.remove();
    $('#jobs-empty', page).hidden = items.length > 0;
    $('#jobs-empty', page).textContent = statusFilter === 'all' ? 'No jobs yet.' : `No ${statusFilter} jobs.`;
    const last = Math.min(total, offset + items.length);
    $('#jobs-range', page).textContent = total ? `${offset + 1}–${last} of ${total}` : '';
    $('#jobs-prev', page).disabled = offset === 0;
    $('#jobs-next', page).disabled = offset + PAGE >= total;
  }

  function makeRow(job) {
    const link = el('a', { href: `#/jobs/${encodeURIComponent(job.id)}`, class: 'mono', title: job.id }, job.id.slice(0, 8));
    const cancel = el('button', { type: 'button', class: 'small cancel', title: 'Cancel this job (its points stay)' }, 'cancel');
    const del = el('button', { type: 'button', class: 'small danger delete', title: 'Delete this job and everything it produced' }, 'delete');
    cancel.addEventListener('click', () => act(job.id, 'cancel', cancel));
    del.addEventListener('click', () => act(job.id, 'delete', del));
    return el('tr', { dataset: { jobId: job.id } },
      el('td', { class: 'id' }, link),
      el('td', { class: 'scenario' }),
      el('td', { class: 'status' }),
      el('td', { class: 'progress num' }),
      el('td', { class: 'accepted num' }),
      el('td', { class: 'rejected' }),
      el('td', { class: 'volume num' }),
      el('td', { class: 'eta num' }),
      el('td', { class: 'actions' }, cancel, del));
  }

  function updateRow(tr, job) {
    const c = (cls) => tr.querySelector(`td.${cls}`);
    const p = job.progress || {};
    c('scenario').textContent = job.scenario?.name || job.scenario?.hash?.slice(0, 12) || '';
    c('scenario').title = job.scenario?.hash ? `scenario ${job.scenario.hash}` : '';
    const st = c('status');
    st.textContent = job.status;
    st.dataset.status = job.status;
    st.title = job.message || '';
    c('progress').textContent = `${p.done ?? 0}/${p.target ?? 0}`;
    c('progress').style.setProperty('--frac', String(p.target ? Math.min(1, p.done / p.target) : 0));
    c('accepted').textContent = String(p.accepted ?? 0);
    const r = rejectedCompact(p);
    c('rejected').textContent = r.text;
    c('rejected').title = r.title + (p.dead ? `; dead: ${p.dead}` : '');
    c('volume').textContent = sci(job.volume);
    c('volume').dataset.value = String(job.volume);
    c('eta').textContent = etaText(job);
    c('eta').title = job.eta ? `expected at ${new Date(job.eta).toLocaleString()}` : '';
    const cancel = tr.querySelector('button.cancel');
    const del = tr.querySelector('button.delete');
    cancel.hidden = !ACTIVE.has(job.status) || !!forbidden;
    del.hidden = !!forbidden;
    for (const b of [cancel, del]) {
      if (forbidden) { b.disabled = true; b.title = forbidden; }
    }
  }

  async function act(id, what, button) {
    button.disabled = true;
    try {
      if (what === 'cancel') await api(`/v1/jobs/${encodeURIComponent(id)}/cancel`, { method: 'POST' });
      else await api(`/v1/jobs/${encodeURIComponent(id)}`, { method: 'DELETE' });
      if (what === 'delete') tbody.querySelector(`tr[data-job-id="${CSS.escape(id)}"]`)?.remove();
      showError('');
    } catch (e) {
      if (e.status === 403) {
        forbidden = e.message || 'This API key may not cancel or delete jobs.';
        for (const b of tbody.querySelectorAll('button.cancel, button.delete')) { b.disabled = true; b.hidden = true; b.title = forbidden; }
        showError(forbidden);
        return;
      }
      showError(e.message);
    } finally {
      if (!forbidden) button.disabled = false;
    }
    load();
  }

  filter.addEventListener('change', () => {
    statusFilter = filter.value;
    offset = 0;
    tbody.replaceChildren();
    load();
  });
  $('#jobs-prev', page).addEventListener('click', () => { offset = Math.max(0, offset - PAGE); load(); });
  $('#jobs-next', page).addEventListener('click', () => { offset += PAGE; load(); });

  (async () => {
    while (!abort.signal.aborted) {
      await load();
      await sleep(5000, abort.signal);
    }
  })();

  return () => abort.abort();
}
