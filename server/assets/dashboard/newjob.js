// The submission form (#/new): a bundled scenario or an uploaded one
// (POST /v1/scenarios, multipart), then POST /v1/jobs. The server judges
// every value: the form sends what was typed and shows each field's
// reason next to its input.

import { api } from './api.js';
import { el, $, $$ } from './util.js';
import { template } from './ui.js';

const TABLES = ['aero_ref', 'body_fit', 'control_eff', 'control_lims'];
const SETTINGS = ['iterations', 'sampler', 'seed', 'max_attempts', 'target_gap'];
// Settings that are decimal numbers (the others are integers or names).
const DECIMAL = new Set(['target_gap']);
const DECIMAL_TEXT = /^-?(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?$/;

// What was typed, kept while the page is left and come back to.
let remembered = null;

/**
 * JSON text of the settings, integers written as typed (a seed may be
 * larger than a double holds exactly); anything else goes as a string,
 * for the server to name.
 */
export function settingsJson(values) {
  const parts = [];
  for (const [k, v] of Object.entries(values)) {
    if (v === '' || v === undefined || v === null) continue;
    const text = String(v).trim();
    if (DECIMAL.has(k) && DECIMAL_TEXT.test(text)) parts.push(`${JSON.stringify(k)}:${Number(text)}`);
    else if (k !== 'sampler' && !DECIMAL.has(k) && /^-?\d+$/.test(text)) parts.push(`${JSON.stringify(k)}:${text.replace(/^(-?)0+(?=\d)/, '$1')}`);
    else parts.push(`${JSON.stringify(k)}:${JSON.stringify(text)}`);
  }
  return `{${parts.join(',')}}`;
}

export function newJobPage(view) {
  const page = template('tpl-new');
  view.append(page);
  const form = $('#new-job', page);
  const formError = $('#form-error', page);
  const submit = $('#submit-job', page);
  let busy = false;

  if (remembered) {
    for (const [k, v] of Object.entries(remembered)) {
      const input = form.elements.namedItem(k);
      if (input && input.type !== 'file' && input.type !== 'radio' && !(input instanceof RadioNodeList)) input.value = v;
    }
    setSource(remembered.source || 'bundled');
  }

  function source() {
    return form.querySelector('input[name=source]:checked')?.value || 'bundled';
  }

  function setSource(s) {
    for (const r of form.querySelectorAll('input[name=source]')) r.checked = r.value === s;
    page.dataset.source = s;
    $('#scenario-bundled', page).disabled = s !== 'bundled';
    for (const input of $$('#upload-fields input', page)) input.classList.toggle('inactive', s !== 'upload');
  }
  setSource(source());
  form.addEventListener('change', (e) => {
    if (e.target.name === 'source') setSource(e.target.value);
    else if (e.target.type === 'file' && e.target.files?.length) setSource('upload');
  });
  form.addEventListener('input', (e) => {
    // A value edited: its old message no longer applies.
    const field = e.target.closest('.field');
    field?.querySelectorAll('.field-error').forEach((n) => n.remove());
    field?.classList.remove('invalid');
  });

  function clearErrors() {
    for (const n of $$('.field-error', form)) n.remove();
    for (const n of $$('.field.invalid', form)) n.classList.remove('invalid');
    formError.replaceChildren();
    formError.hidden = true;
  }

  /** The input a server field name points at, or null. */
  function inputFor(field, stage) {
    const f = String(field || '').replace(/^body\./, '');
    const byName = (n) => form.querySelector(`.field[data-for="${n}"]`);
    if (f.startsWith('settings.')) {
      const key = f.slice('settings.'.length).split('.')[0];
      return SETTINGS.includes(key) ? byName(key) : null;
    }
    if (stage === 'upload') {
      if (f === 'tables') return byName('tables');
      for (const t of TABLES) if (f === t || f.includes(`.${t}`) || f.startsWith(`${t}.`) || f.includes(`${t}.csv`)) return byName(t);
      if (f === 'scenario' || f.startsWith('scenario')) return byName('scenario');
      return null;
    }
    if (f === 'scenario' || f === 'scenario.bundled') return source() === 'bundled' ? byName('bundled') : byName('scenario');
    if (f === 'scenario.hash') return byName('scenario');
    return null;
  }

  function showError(err, stage) {
    const fields = err.fields || [];
    let general = false;
    const head = el('p', { class: 'error-message' }, err.message || 'The server refused the submission.');
    formError.append(head);
    if (err.status === 429 && err.retryAfter) formError.append(el('p', { class: 'small' }, `Try again in ${err.retryAfter} s.`));
    for (const f of fields) {
      const box = el('div', { class: 'field-error', dataset: { field: f.field }, role: 'alert' },
        el('span', { class: 'reason' }, f.reason));
      const target = inputFor(f.field, stage);
      if (target) {
        target.classList.add('invalid');
        target.append(box);
      } else {
        general = true;
        box.prepend(el('code', {}, f.field), ': ');
        formError.append(box);
      }
    }
    formError.hidden = false;
    // The first problem in view.
    const first = form.querySelector('.field.invalid') || formError;
    if (!general && fields.length) first.querySelector('input, select')?.focus({ preventScroll: true });
    first.scrollIntoView({ block: 'nearest' });
  }

  form.addEventListener('submit', async (ev) => {
    ev.preventDefault();
    if (busy) return;
    busy = true;
    submit.disabled = true;
    submit.textContent = 'Submitting…';
    clearErrors();
    const values = Object.fromEntries(SETTINGS.map((k) => [k, form.elements.namedItem(k).value]));
    remembered = { ...values, source: source(), bundled: form.elements.namedItem('bundled').value };
    let stage = 'job';
    try {
      let scenario;
      if (source() === 'upload') {
        stage = 'upload';
        const data = new FormData();
        for (const name of ['scenario', ...TABLES]) {
          const file = form.elements.namedItem(name).files?.[0];
          if (file) data.append(name, file, file.name);
        }
        const stored = await api('/v1/scenarios', { method: 'POST', form: data });
        scenario = `{"hash":${JSON.stringify(stored.hash)}}`;
        stage = 'job';
      } else {
        scenario = `{"bundled":${JSON.stringify(form.elements.namedItem('bundled').value)}}`;
      }
      const body = `{"scenario":${scenario},"settings":${settingsJson(values)}}`;
      const created = await api('/v1/jobs', { method: 'POST', rawJson: body });
      location.hash = `#/jobs/${encodeURIComponent(created.id)}`;
    } catch (e) {
      showError(e, stage);
    } finally {
      busy = false;
      submit.disabled = false;
      submit.textContent = 'Submit job';
    }
  });

  return () => {};
}
