// The Ignition dashboard: hash routes #/jobs (default), #/new and
// #/jobs/<id>. Each page is a function that fills #view and returns its
// teardown (timers, streams, charts).

import { api, askForKey, getKey } from './api.js';
import { $, $$ } from './util.js';
import { hideBanner } from './ui.js';
import { jobsPage } from './jobs.js';
import { newJobPage } from './newjob.js';
import { jobPage } from './job.js';

let teardown = null;

function route() {
  const hash = location.hash.replace(/^#/, '') || '/jobs';
  const view = $('#view');
  if (teardown) {
    try { teardown(); } catch (e) { console.info('teardown', e); }
    teardown = null;
  }
  view.replaceChildren();
  hideBanner();
  let m;
  let page = 'jobs';
  if ((m = /^\/jobs\/([^/?#]+)\/?$/.exec(hash))) {
    page = 'job';
    teardown = jobPage(view, decodeURIComponent(m[1]));
  } else if (/^\/new\/?$/.test(hash)) {
    page = 'new';
    teardown = newJobPage(view);
  } else {
    teardown = jobsPage(view);
  }
  document.body.dataset.page = page;
  for (const a of $$('nav a[data-nav]')) {
    a.classList.toggle('active', a.dataset.nav === page || (page === 'job' && a.dataset.nav === 'jobs'));
  }
}

function showKeyButton() {
  $('#key-change').hidden = !getKey();
}

async function serverInfo() {
  try {
    const v = await api('/v1/version');
    $('#server-info').textContent = `server ${v.version}${v.commit ? ` · ${String(v.commit).slice(0, 8)}` : ''}`;
  } catch {
    $('#server-info').textContent = '';
  }
}

// A stray rejection must never reach the console as an uncaught error:
// API errors are shown where they happen; anything else left over is
// logged quietly.
window.addEventListener('unhandledrejection', (ev) => {
  ev.preventDefault();
  const r = ev.reason;
  if (r?.name === 'AbortError') return;
  console.info('unhandled:', r?.message || r);
});

window.addEventListener('hashchange', route);
$('#key-change').addEventListener('click', () => {
  askForKey('Enter the key to use from now on.').then(() => { showKeyButton(); route(); });
});
document.addEventListener('ignition:key', showKeyButton);
window.addEventListener('storage', showKeyButton);
new MutationObserver(showKeyButton).observe($('#key-panel'), { attributes: true, attributeFilter: ['hidden'] });

performance.mark('ignition:app');
showKeyButton();
serverInfo();
route();
