// pednav's page: sign-in, the API client and the hash router. No build step: plain
// scripts loaded in order (Leaflet, uPlot, this, map.js, pages.js).
'use strict';

const KEY_NAME = 'pednav.key';

/** The API: every request carries the key in a header, never in the URL. */
const api = {
  key() { return sessionStorage.getItem(KEY_NAME); },

  /** fetch with the key; a non-2xx answer throws an Error with the server's detail. */
  async req(path, opts = {}) {
    const headers = Object.assign({}, opts.headers || {});
    const key = api.key();
    if (key) headers.Authorization = 'Bearer ' + key;
    const resp = await fetch(path, Object.assign({}, opts, { headers }));
    if (!resp.ok) {
      let detail = resp.status + ' ' + resp.statusText;
      try {
        const p = await resp.json();
        if (p && p.detail) detail = p.detail;
      } catch (_) { /* not problem+json */ }
      const err = new Error(detail);
      err.status = resp.status;
      throw err;
    }
    return resp;
  },

  async json(path, opts) { return (await api.req(path, opts)).json(); },

  /** Save an export (the key is a header, so a plain link cannot fetch it). */
  async download(path, filename) {
    const blob = await (await api.req(path)).blob();
    const a = document.createElement('a');
    a.href = URL.createObjectURL(blob);
    a.download = filename;
    document.body.appendChild(a);
    a.click();
    a.remove();
    setTimeout(() => URL.revokeObjectURL(a.href), 10000);
  },
};

/** The server's page settings (the tile URL), fetched once. */
let webConfig = null;
async function loadWebConfig() {
  if (!webConfig) webConfig = await (await fetch('/web/config.json')).json();
  return webConfig;
}

/** A DOM element: el('td', {class: 'num'}, 'text', child). */
function el(tag, attrs, ...children) {
  const e = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs || {})) {
    if (v === undefined || v === null || v === false) continue;
    if (k.startsWith('on')) e.addEventListener(k.slice(2), v);
    else if (k === 'dataset') Object.assign(e.dataset, v);
    else e.setAttribute(k, v === true ? '' : v);
  }
  for (const c of children.flat(Infinity)) {
    if (c === null || c === undefined) continue;
    e.append(c instanceof Node ? c : document.createTextNode(String(c)));
  }
  return e;
}

const fmt = {
  num(x, digits = 3) {
    if (x === null || x === undefined) return '—';
    if (typeof x !== 'number') return String(x);
    return Math.abs(x) >= 1000 ? x.toFixed(0) : Number(x.toPrecision(digits)).toString();
  },
  duration(s) {
    if (s === null || s === undefined) return '—';
    const m = Math.floor(s / 60), r = s - 60 * m;
    return m ? `${m} min ${r.toFixed(0)} s` : `${r.toFixed(1)} s`;
  },
  time(iso) { return iso ? new Date(iso).toLocaleString() : '—'; },
};

/** Pages register here: name -> async function(root, arg). */
const pages = {};
/** What the current page must undo when left (timers, sockets). */
let leave = [];

function onLeave(f) { leave.push(f); }

async function route() {
  for (const f of leave) { try { f(); } catch (_) { /* already gone */ } }
  leave = [];
  const root = document.getElementById('main');
  root.replaceChildren();
  for (const k of Object.keys(root.dataset)) delete root.dataset[k];
  const signedIn = !!api.key();
  document.getElementById('signout').hidden = !signedIn;
  if (!signedIn) return signIn(root);
  const [, name, arg] = (location.hash.replace(/^#\/?/, '') || 'sessions').match(/^([^/]*)\/?(.*)$/) || [];
  const page = pages[name || 'sessions'] || pages.sessions;
  document.body.dataset.page = name || 'sessions';
  try {
    await page(root, decodeURIComponent(arg || ''));
  } catch (e) {
    root.append(el('p', { class: 'error', role: 'alert' }, e.message));
  }
}

function signIn(root) {
  document.body.dataset.page = 'signin';
  root.append(document.getElementById('signin-tpl').content.cloneNode(true));
  const form = root.querySelector('#signin');
  form.addEventListener('submit', async (ev) => {
    ev.preventDefault();
    const key = form.querySelector('#key').value.trim();
    sessionStorage.setItem(KEY_NAME, key);
    try {
      await api.json('/v1/sessions?limit=1');
      route();
    } catch (e) {
      sessionStorage.removeItem(KEY_NAME);
      form.querySelector('#signin-error').textContent = e.message;
    }
  });
}

document.getElementById('signout').addEventListener('click', () => {
  sessionStorage.removeItem(KEY_NAME);
  location.hash = '#/';
  route();
});
window.addEventListener('hashchange', route);
window.addEventListener('DOMContentLoaded', route);
