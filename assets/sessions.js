// The sessions page: the owner's sessions newest first, filters and paging as the API has
// them, and the upload (drop or pick a file, with its settings).
'use strict';

/** Upload settings the form offers: [name, label, placeholder]. Every other walk setting
 * keeps its default (the API's `settings` shows them all). */
const UPLOAD_FIELDS = [
  ['name', 'Name', ''],
  ['device', 'Device', ''],
  ['latitude_deg', 'Start latitude [°]', 'none'],
  ['longitude_deg', 'Start longitude [°]', 'none'],
  ['height_m', 'Start height [m]', '0'],
  ['accel_unit', 'Accel unit', 'from the file'],
  ['gyro_unit', 'Gyro unit', 'from the file'],
];
const ROTATIONS = ['auto', 'none', 'continuous', 'back-and-forth'];
/** How often a queued, running or live session is looked at again [ms]. */
const POLL_MS = 500;
/** How often the list is looked at again when nothing in it is under way [ms]. */
const IDLE_POLL_MS = 2000;

pages.sessions = async function (root) {
  const filters = el('form', { class: 'inline card', id: 'filters' },
    el('label', {}, 'Status', el('select', { name: 'status' },
      ['', 'queued', 'running', 'live', 'done', 'failed'].map((s) => el('option', { value: s }, s || 'any')))),
    el('label', {}, 'Name', el('input', { name: 'name' })),
    el('label', {}, 'Device', el('input', { name: 'device' })),
    el('label', {}, 'Created after', el('input', { name: 'created_after', type: 'datetime-local' })),
    el('label', {}, 'Created before', el('input', { name: 'created_before', type: 'datetime-local' })),
    el('button', { type: 'submit' }, 'Filter'));
  const list = el('div', { class: 'card', id: 'sessions' });
  root.append(uploadForm(), filters, list);

  const cursors = [null]; // cursors[i] opens page i
  let pageNo = 0;
  const query = () => {
    const q = new URLSearchParams({ limit: '20' });
    for (const [k, v] of new FormData(filters)) {
      if (!v) continue;
      q.set(k, k.startsWith('created_') ? new Date(v).toISOString() : v);
    }
    if (cursors[pageNo]) q.set('cursor', cursors[pageNo]);
    return q;
  };
  let timer = null;
  onLeave(() => clearTimeout(timer));
  const load = async () => {
    clearTimeout(timer);
    let data;
    try {
      data = await api.json('/v1/sessions?' + query());
    } catch (e) {
      list.replaceChildren(el('p', { class: 'error', role: 'alert' }, e.message));
      return;
    }
    cursors[pageNo + 1] = data.next_cursor;
    list.replaceChildren(sessionTable(data.sessions), el('div', { class: 'player' },
      el('button', { id: 'prev', disabled: pageNo === 0, onclick: () => { pageNo--; load(); } }, '← Newer'),
      el('span', {}, `page ${pageNo + 1}`),
      el('button', { id: 'next', disabled: !data.next_cursor, onclick: () => { pageNo++; load(); } }, 'Older →')));
    // A session being processed updates itself to done or failed; new ones (a live walk
    // begun elsewhere) appear within IDLE_POLL_MS.
    const pending = data.sessions.some((s) => s.status === 'queued' || s.status === 'running' || s.status === 'live');
    timer = setTimeout(load, pending ? POLL_MS : IDLE_POLL_MS);
  };
  filters.addEventListener('submit', (ev) => { ev.preventDefault(); cursors.length = 1; pageNo = 0; load(); });
  document.addEventListener('pednav:uploaded', load);
  onLeave(() => document.removeEventListener('pednav:uploaded', load));
  await load();
};

function sessionTable(sessions) {
  if (!sessions.length) return el('p', {}, 'No sessions.');
  const head = ['Status', 'Name', 'Device', 'Created', 'Duration', 'Distance', 'Steps', 'Error', ''];
  return el('table', {},
    el('thead', {}, el('tr', {}, head.map((h, i) => el('th', { class: i >= 4 && i <= 6 ? 'num' : null }, h)))),
    el('tbody', {}, sessions.map((s) => {
      const m = s.metrics || {};
      return el('tr', { dataset: { id: s.id, status: s.status } },
        el('td', {}, el('span', { class: `status status-${s.status}` }, s.status)),
        el('td', {}, el('a', { href: `#/session/${s.id}` }, s.name || s.id)),
        el('td', {}, s.device || ''),
        el('td', {}, fmt.time(s.created_at)),
        el('td', { class: 'num' }, fmt.duration(m.duration_s)),
        el('td', { class: 'num' }, m.distance_m === undefined ? '—' : `${fmt.num(m.distance_m)} m`),
        el('td', { class: 'num' }, m.steps === undefined ? '—' : m.steps),
        el('td', { class: 'error' }, s.error || ''),
        el('td', {}, s.status === 'live' ? el('a', { href: `#/live/${s.id}` }, 'watch live') : ''));
    })));
}

function uploadForm() {
  const file = el('input', { type: 'file', id: 'file' });
  const drop = el('div', { id: 'drop' }, 'Drop a walk file here, or ', file);
  const status = el('p', { id: 'upload-status', role: 'status' });
  const form = el('form', { class: 'card', id: 'upload' },
    el('h2', {}, 'Upload a walk'), drop,
    el('div', { class: 'inline' },
      el('label', {}, 'Rotation', el('select', { name: 'rotation' }, ROTATIONS.map((r) => el('option', { value: r }, r)))),
      UPLOAD_FIELDS.map(([n, label, ph]) => el('label', {}, label, el('input', { name: n, placeholder: ph }))),
      el('button', { type: 'submit' }, 'Upload')),
    status);
  let chosen = null;
  const pick = (f) => { chosen = f; drop.dataset.file = f.name; drop.firstChild.textContent = `${f.name} (${f.size} bytes) — `; };
  file.addEventListener('change', () => file.files[0] && pick(file.files[0]));
  drop.addEventListener('dragover', (ev) => { ev.preventDefault(); drop.classList.add('over'); });
  drop.addEventListener('dragleave', () => drop.classList.remove('over'));
  drop.addEventListener('drop', (ev) => {
    ev.preventDefault();
    drop.classList.remove('over');
    if (ev.dataTransfer.files[0]) pick(ev.dataTransfer.files[0]);
  });
  form.addEventListener('submit', async (ev) => {
    ev.preventDefault();
    if (!chosen) { status.className = 'error'; status.textContent = 'Choose a walk file first.'; return; }
    const q = new URLSearchParams();
    for (const [k, v] of new FormData(form)) {
      if (typeof v === 'string' && v.trim() && !(k === 'rotation' && v === 'auto')) q.set(k, v.trim());
    }
    status.className = '';
    status.textContent = 'Uploading…';
    try {
      const resp = await api.req('/v1/sessions?' + q, {
        method: 'POST', headers: { 'Content-Type': 'application/octet-stream' }, body: chosen,
      });
      const s = await resp.json();
      status.replaceChildren('Uploaded: ', el('a', { href: `#/session/${s.id}`, id: 'uploaded' }, s.name || s.id), ` (${s.status})`);
      document.dispatchEvent(new Event('pednav:uploaded'));
    } catch (e) {
      status.className = 'error';
      status.setAttribute('role', 'alert');
      status.textContent = e.message;
    }
  });
  return form;
}
