// Tiles: with an unreachable tile server the walk still draws (on WGS84, tiles failing);
// a walk without a start point is drawn in local metres even when tiles are configured.
'use strict';

const { test, before, after } = require('node:test');
const assert = require('node:assert/strict');
const { startServer, client, browser, signIn, shot, thinnedCount, SHORT_WALK } = require('./harness');

const SPACING_M = 0.05;
// Port 9 (discard) on loopback: nothing listens, every tile request is refused at once.
const UNREACHABLE = 'http://127.0.0.1:9/{z}/{x}/{y}.png';

let server, key, b;
before(async () => {
  server = await startServer(['--tiles-url', UNREACHABLE]);
  key = server.key('alice');
  b = await browser();
});
after(async () => {
  if (b) await b.close();
  if (server) await server.stop();
});

async function drawn(page) {
  await page.waitForSelector('body[data-drawn]');
  return page.evaluate(() => ({
    mode: window.pednavView.mode,
    every: window.pednavView.every,
    drawn: window.pednavView.map.track.getLatLngs().length,
    footfalls: window.pednavView.map.count('footfall'),
    note: document.querySelector('#map-note').hidden ? '' : document.querySelector('#map-note').textContent,
  }));
}

test('unreachable tiles: the track and footfalls still draw', async () => {
  const api = client(server.base, key);
  const withStart = await api.upload(SHORT_WALK, 'latitude_deg=51.5&longitude_deg=-0.12&name=on%20tiles');
  const noStart = await api.upload(SHORT_WALK, 'name=no%20start');
  await api.wait(withStart);
  await api.wait(noStart);
  const { page, errors } = b;
  await signIn(page, server.base, key);

  await page.goto(`${server.base}/#/session/${withStart}`);
  const v = await drawn(page);
  assert.equal(v.mode, 'tiles');
  await page.waitForSelector('#map[data-tile-errors]');
  await page.waitForSelector('#map-note:not([hidden])');
  const traj = await api.json(`/v1/sessions/${withStart}/trajectory?every=${v.every}`);
  assert.equal(v.drawn, thinnedCount(traj.points, SPACING_M));
  const g = await api.json(`/v1/sessions/${withStart}/trajectory.geojson?every=1000000000`);
  assert.equal(v.footfalls, g.features.length - 1);
  assert.match((await drawn(page)).note, /tiles failed to load/);
  await shot(page, 'session-tiles-unreachable');

  await page.goto(`${server.base}/#/session/${noStart}`);
  await page.waitForFunction(() => window.pednavView && window.pednavView.mode === 'local');
  const w = await drawn(page);
  assert.match(w.note, /no start point/);
  assert.ok(w.drawn > 100);
  assert.ok(await page.evaluate(() => window.pednavView.map.count('grid-line')) > 4);
  assert.deepEqual(errors, []);
});
