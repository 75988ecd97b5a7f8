// Live updates of one job: the server-sent-events stream
// (GET /v1/jobs/{id}/events) with reconnection, or polling when the
// stream is not there or keeps failing.

import { api, readEventStream } from './api.js';
import { sleep } from './util.js';

export const FINISHED = new Set(['done', 'failed', 'cancelled']);

// The events route answered 404 once: this server has none, do not ask again.
let eventsMissing = false;

export class JobFeed {
  /**
   * @param {string} id job id
   * @param {object} on callbacks: job(job), hull(event data), end(job), mode(string, detail)
   */
  constructor(id, on) {
    this.id = id;
    this.on = on;
    this.abort = new AbortController();
    this.lastEventId = null;
    this.ended = false;
    this.mode = '';
  }

  get stopped() { return this.abort.signal.aborted; }

  start() {
    this.run().catch((e) => {
      if (!this.stopped) this.setMode('error', String(e?.message || e));
    });
  }

  stop() { this.abort.abort(); }

  setMode(mode, detail = '') {
    this.mode = mode;
    this.on.mode?.(mode, detail);
  }

  async run() {
    if (eventsMissing) return this.poll('the server has no event stream');
    const path = `/v1/jobs/${encodeURIComponent(this.id)}/events`;
    let failures = 0;
    let delay = 1000;
    while (!this.stopped && !this.ended) {
      let opened = false;
      let why = 'the stream closed';
      try {
        await readEventStream(path, {
          lastEventId: this.lastEventId,
          signal: this.abort.signal,
          onOpen: () => { opened = true; this.setMode('stream'); },
          onEvent: (ev) => this.dispatch(ev),
        });
      } catch (e) {
        if (this.stopped) return;
        if (e?.status === 404 || e?.status === 405 || e?.status === 501) {
          eventsMissing = true;
          return this.poll('the server has no event stream');
        }
        why = e?.status ? `the stream answered ${e.status}` : 'the stream dropped';
      }
      if (this.stopped || this.ended) return;
      if (opened) { failures = 0; delay = 1000; }
      failures += 1;
      if (failures >= 3) return this.poll(`${why} three times`);
      this.setMode('reconnecting', `${why}; again in ${Math.round(delay / 1000)} s`);
      await sleep(delay, this.abort.signal);
      delay = Math.min(delay * 2, 10000);
    }
  }

  dispatch(ev) {
    if (ev.id) this.lastEventId = ev.id;
    let data;
    try { data = JSON.parse(ev.data); } catch { return; }
    if (ev.type === 'job') {
      this.on.job?.(data);
    } else if (ev.type === 'hull') {
      this.on.hull?.(data);
    } else if (ev.type === 'gone') {
      this.ended = true;
      this.on.gone?.(data);
      this.setMode('gone');
      this.abort.abort();
    } else if (ev.type === 'end') {
      this.ended = true;
      this.on.job?.(data);
      this.on.end?.(data);
      this.setMode('ended');
      this.abort.abort();
    }
  }

  /** The fallback: the job every 2 s, the hull every 5 s, until the job ends. */
  async poll(reason) {
    this.setMode('polling', reason);
    const jobPath = `/v1/jobs/${encodeURIComponent(this.id)}`;
    let lastHull = 0;
    let errors = 0;
    while (!this.stopped) {
      try {
        const job = await api(jobPath, { signal: this.abort.signal });
        if (this.stopped) return;
        errors = 0;
        this.on.job?.(job);
        const now = performance.now();
        if (FINISHED.has(job.status)) {
          this.ended = true;
          this.on.hull?.(null);
          this.on.end?.(job);
          this.setMode('ended');
          return;
        }
        if (now - lastHull >= 5000) {
          lastHull = now;
          this.on.hull?.(null);
        }
        if (this.mode !== 'polling') this.setMode('polling', reason);
      } catch (e) {
        if (this.stopped || e?.name === 'AbortError') return;
        errors += 1;
        this.setMode('poll-error', e?.message || String(e));
        if (e?.status === 404) { this.on.gone?.(null); this.setMode('gone'); return; } // deleted
      }
      await sleep(errors ? Math.min(2000 * 2 ** errors, 10000) : 2000, this.abort.signal);
    }
  }
}
