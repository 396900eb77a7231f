// The session page: the track and every footfall on the map, playback, the metrics panel,
// plots, exports, reprocess and delete.
'use strict';

/** Points fetched for the map and plots: `every` is chosen so that no more than this many
 * come (an hour at 200 Hz is 720,000 samples; 20,000 is a point every 0.18 s of walk, and
 * the map then keeps one per 5 cm walked). Footfalls come apart and are never thinned. */
const MAX_FETCHED_POINTS = 20000;
/** Speed is the distance walked over this window of walk time [s], to tame sample noise. */
const SPEED_WINDOW_S = 0.5;
/** `every` large enough that a track gives only its first and last point. */
const ONLY_ENDS = 1000000000;

/** Units by the metric's name, as the API names them (`_m`, `_deg_s`, …). */
function unitOf(key) {
  const rules = [['_m_s2', 'm/s²'], ['_deg_s', '°/s'], ['_deg', '°'], ['_percent', '%'],
    ['_m', 'm'], ['_s', 's'], ['_hz', 'Hz'], ['_fraction', '(fraction)']];
  for (const [suffix, unit] of rules) if (key.endsWith(suffix)) return unit;
  return '';
}

/** Every metric as [dotted key, value], objects flattened, arrays kept whole. */
function flatten(obj, prefix = '') {
  const out = [];
  for (const [k, v] of Object.entries(obj || {})) {
    const key = prefix ? `${prefix}.${k}` : k;
    if (v && typeof v === 'object' && !Array.isArray(v)) out.push(...flatten(v, key));
    else out.push([key, v]);
  }
  return out;
}

function metricsPanel(metrics) {
  return el('dl', { class: 'metrics', id: 'metrics' }, flatten(metrics).map(([k, v]) => {
    const unit = unitOf(k.split('.').pop());
    const shown = Array.isArray(v) ? v.map((x) => fmt.num(x)).join(', ') : fmt.num(v);
    return [el('dt', {}, k), el('dd', { dataset: { key: k, value: JSON.stringify(v) } }, unit ? `${shown} ${unit}` : shown)];
  }));
}

pages.session = async function (root, id) {
  const s = await api.json(`/v1/sessions/${encodeURIComponent(id)}`);
  root.append(el('h1', {}, s.name || s.id, ' ', el('span', { class: `status status-${s.status}`, id: 'status' }, s.status)));
  if (s.status !== 'done') {
    if (s.error) root.append(el('p', { class: 'error', role: 'alert' }, s.error));
    if (s.status === 'live') root.append(el('p', {}, el('a', { href: `#/live/${s.id}` }, 'Watch it live')));
    if (s.status === 'queued' || s.status === 'running' || s.status === 'live') {
      const timer = setTimeout(route, POLL_MS);
      onLeave(() => clearTimeout(timer));
    }
    root.append(actions(s));
    return;
  }
  const config = await loadWebConfig();
  const mode = config.tiles_url && s.start.given ? 'tiles' : 'local';
  const every = Math.max(1, Math.ceil(s.metrics.samples / MAX_FETCHED_POINTS));
  const base = `/v1/sessions/${s.id}`;
  // In local metres one CSV carries the track and the footfalls: one read of the stored
  // track on the server, and no JSON to render and compress. On tiles the points need
  // latitude and longitude, which the JSON and the GeoJSON give.
  // The bias series comes beside the track; a session processed before the server kept it
  // answers 409 with what to do, which the plot's place shows.
  const biasesP = api.json(`${base}/biases`).catch((e) => ({ error: e.message }));
  const { points, footfalls } = mode === 'local' ? await csvTrack(base, every)
    : await Promise.all([api.json(`${base}/trajectory?every=${every}`), geojsonFootfalls(base)])
      .then(([traj, ff]) => ({ points: traj.points, footfalls: ff }));
  const biases = await biasesP;
  const timings = { fetched: performance.now() };

  const mapDiv = el('div', { id: 'map' });
  const note = el('p', { class: 'note', id: 'map-note', hidden: true });
  const side = el('div', {}, el('div', { class: 'card' }, el('h2', {}, 'Metrics'), metricsPanel(s.metrics)), actions(s));
  const player = el('div', { class: 'player' });
  root.append(el('div', { class: 'layout' }, el('div', { class: 'card' }, mapDiv, note, player), side));
  const plots = el('div', { class: 'plots card' });
  root.append(plots);

  const wm = new WalkMap(mapDiv, mode, config.tiles_url);
  wm.onTileError = (n) => { note.hidden = false; note.textContent = `Map tiles failed to load (${n}); the walk is drawn without them.`; };
  if (mode === 'local') {
    note.hidden = false;
    note.textContent = s.start.given ? 'Local metres from the start (no tile server configured).'
      : 'Local metres from the start (the upload gave no start point).';
  }
  const drawn = wm.drawTrack(points);
  timings.track = performance.now();
  wm.drawFootfalls(footfalls);
  timings.footfalls = performance.now();
  if (points.length) setupPlayer(player, wm, points, footfalls);
  drawPlots(plots, points, biases);
  timings.plots = performance.now();
  // What the tests read: the page's own layers, and when each part was drawn [ms since the
  // page's navigation began].
  window.pednavView = { map: wm, points, every, drawn, footfalls: footfalls.length, biases, mode, timings };
  document.body.dataset.drawn = String(drawn);
  onLeave(() => { delete document.body.dataset.drawn; wm.map.remove(); });
};

/** The track and footfalls of trajectory.csv (kind,index,t,north,east,down are the last six
 * columns; the name and device before them may be quoted and hold commas). */
async function csvTrack(base, every) {
  const text = await (await api.req(`${base}/trajectory.csv?every=${every}`)).text();
  const points = [], footfalls = [];
  for (const row of text.trim().split('\r\n').slice(1)) {
    const f = row.split(',').slice(-6);
    // A quoted name holding a line break splits its row here: the piece before the break
    // has no kind in its place and is skipped, the piece after it holds the numbers.
    if (f[0] !== 'path' && f[0] !== 'footfall') continue;
    const p = { index: +f[1], t: +f[2], north: +f[3], east: +f[4], down: +f[5] };
    (f[0] === 'footfall' ? footfalls : points).push(p);
  }
  return { points, footfalls };
}

async function geojsonFootfalls(base) {
  const g = await api.json(`${base}/trajectory.geojson?every=${ONLY_ENDS}`);
  return g.features.filter((f) => f.properties.kind === 'footfall').map((f) => ({
    index: f.properties.index, t: f.properties.t,
    lon: f.geometry.coordinates[0], lat: f.geometry.coordinates[1],
  }));
}

function setupPlayer(box, wm, points, footfalls) {
  const t0 = points[0].t, t1 = points[points.length - 1].t;
  const slider = el('input', { type: 'range', id: 'slider', min: t0, max: t1, step: 'any', value: t0 });
  const clock = el('span', { id: 'clock' });
  const play = el('button', { id: 'play' }, 'Play');
  const speed = el('select', { id: 'speed' }, [1, 5, 20, 100].map((x) => el('option', { value: x }, `${x}×`)));
  const show = (t) => {
    const p = positionAt(points, t);
    wm.moveMarker(p);
    slider.value = t;
    clock.textContent = `${(t - t0).toFixed(2)} s`;
    box.dataset.t = t;
  };
  let raf = null, last = null;
  const stop = () => { if (raf) cancelAnimationFrame(raf); raf = null; play.textContent = 'Play'; };
  const frame = (now) => {
    if (last !== null) {
      const t = Math.min(t1, +slider.value + ((now - last) / 1000) * +speed.value);
      show(t);
      if (t >= t1) return stop();
    }
    last = now;
    raf = requestAnimationFrame(frame);
  };
  play.addEventListener('click', () => {
    if (raf) return stop();
    if (+slider.value >= t1) show(t0);
    last = null;
    play.textContent = 'Pause';
    raf = requestAnimationFrame(frame);
  });
  // Step: to the next (or previous) footfall.
  const times = footfalls.map((f) => f.t).filter((t) => t >= t0 && t <= t1);
  const step = (dir) => {
    stop();
    const t = +slider.value;
    const next = dir > 0 ? times.find((x) => x > t + 1e-6) : [...times].reverse().find((x) => x < t - 1e-6);
    show(next === undefined ? (dir > 0 ? t1 : t0) : next);
  };
  slider.addEventListener('input', () => { stop(); show(+slider.value); });
  box.append(el('button', { id: 'back', title: 'previous footfall', onclick: () => step(-1) }, '◀ footfall'), play,
    el('button', { id: 'step', title: 'next footfall', onclick: () => step(1) }, 'footfall ▶'), slider, clock, speed);
  onLeave(stop);
  show(t0);
}

function drawPlots(box, points, biases) {
  const t = points.map((p) => p.t - points[0].t);
  const height = points.map((p) => -p.down);
  const speed = new Array(points.length).fill(null);
  for (let i = 0, j = 0; i < points.length; i++) {
    while (j < i && points[i].t - points[j].t > SPEED_WINDOW_S) j++;
    const a = points[j], b = points[i], dt = b.t - a.t;
    if (dt > 0) speed[i] = Math.hypot(b.north - a.north, b.east - a.east) / dt;
  }
  const width = Math.max(300, (box.clientWidth || 900) / 2 - 40);
  const plot = (title, label, y, id) => {
    const div = el('div', { id });
    box.append(div);
    new uPlot({ title, width, height: 220, series: [{ label: 'walk time [s]' }, { label, stroke: '#1d6fd1' }],
      axes: [{}, { label }], scales: { x: { time: false } } }, [t, y], div);
  };
  plot('Height above the start', 'height [m]', height, 'plot-height');
  plot('Horizontal speed of the foot', 'speed [m/s]', speed, 'plot-speed');
  biasPlot(box, biases, points[0].t, width);
}

/** The gyro bias estimates about x, y and z over walk time, each with its ±1σ band. */
function biasPlot(box, b, t0, width) {
  const div = el('div', { id: 'plot-bias' });
  box.append(div);
  if (b.error) { div.append(el('p', { class: 'note' }, b.error)); return; }
  const colors = ['#d62828', '#2a9d8f', '#1d6fd1'];
  const data = [b.t.map((t) => t - t0)];
  const series = [{ label: 'walk time [s]' }];
  const bands = [];
  ['x', 'y', 'z'].forEach((axis, i) => {
    const m = b.gyro_bias_deg_s.map((v) => v[i]), s = b.gyro_bias_sigma_deg_s.map((v) => v[i]);
    data.push(m.map((x, k) => x + s[k]), m, m.map((x, k) => x - s[k]));
    const first = series.length;
    series.push({ label: `${axis} + 1σ`, stroke: colors[i] + '66', width: 1 },
      { label: `${axis} [°/s]`, stroke: colors[i], width: 1.5 },
      { label: `${axis} − 1σ`, stroke: colors[i] + '66', width: 1 });
    bands.push({ series: [first, first + 2], fill: colors[i] + '22' });
  });
  new uPlot({ title: 'Gyro bias estimates, ±1σ', width, height: 260, series, bands,
    axes: [{}, { label: 'bias [°/s]' }], scales: { x: { time: false } } }, data, div);
}

function actions(s) {
  const base = `/v1/sessions/${s.id}`;
  const box = el('div', { class: 'card', id: 'actions' }, el('h2', {}, 'Export, reprocess, delete'));
  const msg = el('p', { role: 'status', id: 'action-status' });
  const fail = (e) => { msg.className = 'error'; msg.textContent = e.message; };
  if (s.status === 'done') {
    box.append(el('div', { class: 'player' }, ['gpx', 'kml', 'csv'].map((ext) => {
      const needsStart = ext !== 'csv' && !s.start.given;
      return el('button', {
        id: `export-${ext}`, disabled: needsStart,
        title: needsStart ? 'needs a start point: reprocess with a start latitude and longitude' : null,
        onclick: () => api.download(`${base}/trajectory.${ext}`, `${s.id}.${ext}`).catch(fail),
      }, ext.toUpperCase());
    })));
  }
  const form = el('form', { class: 'inline', id: 'reprocess' },
    el('label', {}, 'Rotation', el('select', { name: 'rotation' },
      el('option', { value: '' }, 'unchanged'), ROTATIONS.map((r) => el('option', { value: r }, r)))),
    el('label', {}, 'Start latitude [°]', el('input', { name: 'latitude_deg' })),
    el('label', {}, 'Start longitude [°]', el('input', { name: 'longitude_deg' })),
    el('label', {}, 'Start height [m]', el('input', { name: 'height_m' })),
    el('button', { type: 'submit' }, 'Reprocess'));
  form.addEventListener('submit', async (ev) => {
    ev.preventDefault();
    const body = {};
    // Numbers go as JSON numbers (the API's type); text it cannot read goes as typed, and
    // the server's answer names the field.
    for (const [k, v] of new FormData(form)) {
      if (v) body[k] = k === 'rotation' || Number.isNaN(Number(v)) ? v : Number(v);
    }
    try {
      await api.req(`${base}/reprocess`, { method: 'POST', headers: { 'Content-Type': 'application/json' }, body: JSON.stringify(body) });
      route();
    } catch (e) { fail(e); }
  });
  const del = el('button', { id: 'delete', onclick: async () => {
    if (!confirm(`Delete session ${s.name || s.id} and everything stored for it?`)) return;
    try {
      await api.req(base, { method: 'DELETE' });
      location.hash = '#/';
    } catch (e) { fail(e); }
  } }, 'Delete');
  box.append(form, el('p', {}, del), msg);
  return box;
}
