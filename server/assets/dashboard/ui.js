// Page-level pieces shared by the pages: the banner and the templates.

import { $ } from './util.js';

export function showBanner(text, kind = 'error') {
  const b = $('#banner');
  b.textContent = text;
  b.className = `banner ${kind}`;
  b.hidden = false;
}

export function hideBanner() {
  const b = $('#banner');
  b.hidden = true;
  b.textContent = '';
}

/** Clones a <template> of index.html. */
export function template(id) {
  return document.getElementById(id).content.firstElementChild.cloneNode(true);
}

