// The sessions and session pages in a real browser against the real server.
'use strict';

const { test, before, after } = require('node:test');
const assert = require('node:assert/strict');
const fs = require('node:fs');
const os = require('node:os');
const path = require('node:path');
const { startServer, client, browser, signIn, shot, thinnedCount, SHORT_WALK } = require('./harness');

/** The page's distance thinning (assets/map.js MIN_SPACING_M) [m]; the drawn extent may
 * fall short of the track's by at most this. */
const SPACING_M = 0.05;
/** Walk time played before the marker is looked at again [s]: past the x-io walk's first
 * standstill (16 s). */
const PLAY_TO_S = 25;

let server, alice, bob, b;
before(async () => {
  server = await startServer();
  alice = server.key('alice');
  bob = server.key('bob');
  b = await browser();
});
after(async () => {
  if (b) await b.close();
  if (server) await server.stop();
});

/** Footfall count, trajectory and metrics, as the API gives them. */
async function fromApi(api, id, every) {
  const traj = await api.json(`/v1/sessions/${id}/trajectory?every=${every}`);
  const csv = await (await api.req(`/v1/sessions/${id}/trajectory.csv?every=1000000000`)).text();
  const footfalls = csv.trim().split('\r\n').filter((r) => r.split(',')[3] === 'footfall').length;
  const s = await api.json(`/v1/sessions/${id}`);
  return { points: traj.points, footfalls, metrics: s.metrics };
}

function flatten(obj, prefix = '') {
  return Object.entries(obj).flatMap(([k, v]) => {
    const key = prefix ? `${prefix}.${k}` : k;
    return v && typeof v === 'object' && !Array.isArray(v) ? flatten(v, key) : [[key, v]];
  });
}

test('sign in, upload the x-io walk through the page, the session page draws it', async () => {
  const { page, errors } = b;
  await signIn(page, server.base, alice);
  await shot(page, 'sessions-empty');
  await page.setInputFiles('#file', SHORT_WALK);
  await page.fill('#upload input[name=name]', 'x-io short walk');
  await page.fill('#upload input[name=device]', 'x-io NGIMU');
  await page.click('#upload button[type=submit]');
  await page.waitForSelector('#uploaded');
  // The list updates itself until the session is done.
  await page.waitForSelector('#sessions tr[data-status=done]', { timeout: 120000 });
  const row = await page.$eval('#sessions tr[data-status=done]', (tr) => ({
    id: tr.dataset.id, text: tr.textContent,
  }));
  assert.match(row.text, /x-io short walk/);
  assert.match(row.text, /x-io NGIMU/);
  await shot(page, 'sessions');

  await page.click(`#sessions tr[data-id="${row.id}"] a`);
  await page.waitForSelector('body[data-drawn]');
  await page.waitForSelector('#plot-speed .u-wrap');
  const view = await page.evaluate(() => {
    const v = window.pednavView;
    const bnds = v.map.track.getBounds();
    return {
      mode: v.mode, every: v.every, drawn: v.map.track.getLatLngs().length,
      south: bnds.getSouth(), north: bnds.getNorth(), west: bnds.getWest(), east: bnds.getEast(),
      footfallPaths: v.map.count('footfall'),
      trackPaths: v.map.count('track'),
      grid: v.map.count('grid-line'),
      canvas: document.querySelectorAll('#map canvas').length,
      scale: document.querySelector('.leaflet-control-scale-line').textContent,
    };
  });
  const api = client(server.base, alice);
  const want = await fromApi(api, row.id, view.every);
  // The local-metres mode: no tile server is configured.
  assert.equal(view.mode, 'local');
  assert.ok(view.grid > 4, `grid lines: ${view.grid}`);
  assert.match(view.scale, /^\d+ k?m$/);
  assert.equal(view.trackPaths, 1, 'one track');
  assert.equal(view.canvas, 1, 'drawn on one canvas');
  assert.equal(view.drawn, thinnedCount(want.points, SPACING_M));
  assert.ok(view.drawn > 100, `${view.drawn} points drawn`);
  const n = want.points.map((p) => p.north), e = want.points.map((p) => p.east);
  for (const [got, exp] of [[view.south, Math.min(...n)], [view.north, Math.max(...n)],
    [view.west, Math.min(...e)], [view.east, Math.max(...e)]]) {
    assert.ok(Math.abs(got - exp) <= SPACING_M, `extent ${got} vs ${exp}`);
  }
  assert.equal(view.footfallPaths, want.footfalls, 'one marker per footfall');
  assert.ok(want.footfalls > 5);

  // The metrics panel holds every field of `metrics`, with the API's value.
  const panel = await page.$$eval('#metrics dd', (dds) => dds.map((d) => [d.dataset.key, d.dataset.value, d.textContent]));
  const flat = flatten(want.metrics);
  assert.equal(panel.length, flat.length);
  for (const [[key, value, text], [wkey, wvalue]] of panel.map((p, i) => [p, flat[i]])) {
    assert.equal(key, wkey);
    assert.deepEqual(JSON.parse(value), wvalue, key);
    if (typeof wvalue === 'number') assert.ok(text.startsWith(String(Number(wvalue.toPrecision(3)))) || Math.abs(wvalue) >= 1000, `${key}: ${text}`);
  }
  assert.match(await page.$eval('dd[data-key=distance_m]', (d) => d.textContent), / m$/);

  // The gyro bias plot has the API's series: three estimates, each with its ±1σ lines.
  await page.waitForSelector('#plot-bias .u-wrap');
  const biases = await api.json(`/v1/sessions/${row.id}/biases`);
  const plotted = await page.evaluate(() => window.pednavView.biases);
  assert.deepEqual(plotted, biases);
  assert.ok(biases.t.length >= 1000, `${biases.t.length} bias rows`);
  const legend = await page.$$eval('#plot-bias .u-legend .u-series', (s) => s.map((x) => x.textContent));
  assert.equal(legend.length, 1 + 3 * 3, legend.join(' | '));
  await shot(page, 'session');

  // Playback: play moves the marker along the track in walk time; step goes to a footfall.
  const marker = () => page.evaluate(() => {
    const ll = window.pednavView.map.marker.getLatLng();
    return { n: ll.lat, e: ll.lng, t: +document.querySelector('.player').dataset.t };
  });
  const m0 = await marker();
  // The x-io walk stands still for its first 16 s and ends where it began (a loop, 41.6 s):
  // play at 20x to about 25 s, mid-loop.
  await page.selectOption('#speed', '20');
  await page.click('#play');
  await page.waitForFunction((until) => +document.querySelector('.player').dataset.t > until, m0.t + PLAY_TO_S);
  await page.click('#play');
  const m1 = await marker();
  assert.ok(m1.t > m0.t + PLAY_TO_S, `walk time ${m0.t} -> ${m1.t}`);
  assert.ok(Math.hypot(m1.n - m0.n, m1.e - m0.e) > 0.5, `the marker moved: ${JSON.stringify([m0, m1])}`);
  // Where the API's track is at that walk time (interpolated here, independently).
  const pts = want.points;
  const k = pts.findIndex((p) => p.t > m1.t);
  const w = (m1.t - pts[k - 1].t) / (pts[k].t - pts[k - 1].t);
  const at = (f) => pts[k - 1][f] + w * (pts[k][f] - pts[k - 1][f]);
  assert.ok(Math.hypot(m1.n - at('north'), m1.e - at('east')) < 0.01, 'the marker is on the track');
  await page.click('#step');
  const m2 = await marker();
  assert.ok(m2.t > m1.t);
  assert.deepEqual(errors, []);
});

test('another owner cannot open the session; a bad upload shows the server\'s error', async () => {
  const api = client(server.base, alice);
  const id = await api.upload(SHORT_WALK, 'name=mine');
  await api.wait(id);
  const other = await browser();
  try {
    const page = other.page;
    await signIn(page, server.base, bob);
    await page.goto(`${server.base}/#/session/${id}`);
    const text = await page.textContent('main [role=alert]');
    const answer = await client(server.base, bob).req(`/v1/sessions/${id}`);
    assert.equal(answer.status, 404);
    assert.equal(text, (await answer.json()).detail);
    assert.equal(await page.$('#map'), null, 'no map of another owner\'s walk');
    await shot(page, 'other-owner');

    await page.goto(`${server.base}/#/`);
    await page.waitForSelector('#upload');
    const bad = path.join(fs.mkdtempSync(path.join(os.tmpdir(), 'pednav-bad-')), 'bad.csv');
    fs.writeFileSync(bad, 'this is not,a walk\n1,2\n');
    // Dropped on the page, as a user drags a file in.
    const dropped = await page.evaluateHandle((text) => {
      const dt = new DataTransfer();
      dt.items.add(new File([text], 'bad.csv', { type: 'text/csv' }));
      return dt;
    }, fs.readFileSync(bad, 'utf8'));
    await page.dispatchEvent('#drop', 'drop', { dataTransfer: dropped });
    await page.waitForSelector('#drop[data-file="bad.csv"]');
    await page.click('#upload button[type=submit]');
    await page.waitForSelector('#upload-status.error');
    const shown = await page.textContent('#upload-status');
    const direct = await client(server.base, bob).req('/v1/sessions', {
      method: 'POST', headers: { 'Content-Type': 'application/octet-stream' }, body: fs.readFileSync(bad),
    });
    assert.ok(direct.status >= 400 && direct.status < 500, `status ${direct.status}`);
    assert.equal(shown, (await direct.json()).detail);
    await shot(page, 'bad-upload');
  } finally {
    await other.close();
  }
});

test('reprocess with a start point, then delete after the confirmation', async () => {
  const api = client(server.base, alice);
  const id = await api.upload(SHORT_WALK, 'name=to%20reprocess');
  await api.wait(id);
  const { page, errors } = b;
  await page.goto(`${server.base}/#/session/${id}`);
  // This session's page, not the one the last test left open.
  await page.waitForSelector('h1:has-text("to reprocess")');
  await page.waitForSelector('body[data-drawn]');
  // Without a start point GPX and KML cannot be had.
  assert.equal(await page.$eval('#export-gpx', (x) => x.disabled), true);
  await page.fill('#reprocess input[name=latitude_deg]', '51.5');
  await page.fill('#reprocess input[name=longitude_deg]', '-0.12');
  await page.click('#reprocess button[type=submit]');
  // The page follows the session through the queue to done, now with a start point.
  await page.waitForSelector('#export-gpx:not([disabled])', { timeout: 60000 });
  const s = await api.json(`/v1/sessions/${id}`);
  assert.equal(s.status, 'done');
  assert.equal(s.start.given, true);
  assert.equal(s.start.latitude_deg, 51.5);

  // Delete asks first: dismissed, nothing goes; accepted, the session is gone.
  const answers = [];
  const onDialog = (d) => { answers.push(d.message()); (answers.length === 1 ? d.dismiss() : d.accept()); };
  page.on('dialog', onDialog);
  try {
    await page.click('#delete');
    for (const until = Date.now() + 5000; answers.length < 1 && Date.now() < until;) {
      await new Promise((r) => setTimeout(r, 20));
    }
    assert.equal(answers.length, 1);
    assert.equal((await api.req(`/v1/sessions/${id}`)).status, 200);
    await page.click('#delete');
    await page.waitForSelector('body[data-page=sessions] #sessions');
    assert.equal(answers.length, 2);
    assert.match(answers[1], /Delete session to reprocess/);
    assert.equal((await api.req(`/v1/sessions/${id}`)).status, 404);
  } finally {
    page.off('dialog', onDialog);
  }
  assert.deepEqual(errors, []);
});
