// Page weight and speed: the session page of a one-hour simulated walk (about 720,000
// samples at 200 Hz) draws every footfall from a bounded fetch, and prints how long it took.
// The time is checked against a budget only when PEDNAV_PAGE_BUDGET_MS is set (e.g. 2000, the
// issue's): on a shared machine a wall-clock limit fails with the load, not with the page,
// and CI must not. The figure the README quotes is timed from outside (open-page.js).
'use strict';

const { test, before, after } = require('node:test');
const assert = require('node:assert/strict');
const { execFileSync } = require('node:child_process');
const fs = require('node:fs');
const os = require('node:os');
const path = require('node:path');
const { startServer, client, browser, signIn, shot, BIN } = require('./harness');

/** From navigation to the track, footfalls and plots drawn [ms], if asked for. */
const OPEN_BUDGET_MS = process.env.PEDNAV_PAGE_BUDGET_MS ? Number(process.env.PEDNAV_PAGE_BUDGET_MS) : null;
/** The page's MAX_FETCHED_POINTS (assets/session.js). */
const MAX_FETCHED_POINTS = 20000;
/** 126 rounds of the simulator's office loop (28.56 s each, after a 12 s standstill) make
 * 3,610 s of walk at 200 Hz. */
const ROUNDS = '126';
const HOUR_SAMPLES = 720000;
const PROCESS_DEADLINE_MS = 600000;

let server, key, b, dir;
before(async () => {
  server = await startServer();
  key = server.key('alice');
  b = await browser();
  dir = fs.mkdtempSync(path.join(os.tmpdir(), 'pednav-hour-'));
});
after(async () => {
  if (b) await b.close();
  if (server) await server.stop();
  if (dir) fs.rmSync(dir, { recursive: true, force: true });
});

/** Open the session page and wait until it has drawn; the wall-clock time and what moved. */
async function open(page, url) {
  // From a blank page, so that this is a whole page load (a hash change would not be).
  await page.goto('about:blank');
  const t0 = Date.now();
  await page.goto(url);
  await page.waitForSelector('body[data-drawn]');
  await page.waitForSelector('#plot-speed .u-wrap');
  await page.waitForSelector('#plot-bias .u-wrap');
  const ms = Date.now() - t0;
  const timings = await page.evaluate(() => window.pednavView.timings);
  const weight = await page.evaluate(() => performance.getEntriesByType('resource')
    .concat(performance.getEntriesByType('navigation'))
    .reduce((a, r) => ({ transfer: a.transfer + r.transferSize, decoded: a.decoded + r.decodedBodySize }), { transfer: 0, decoded: 0 }));
  return { ms, weight, timings };
}

test('the session page of a one-hour walk draws every footfall from a bounded fetch', { timeout: 900000 }, async () => {
  execFileSync(BIN, ['simulate', '--out', dir, '--rounds', ROUNDS], { stdio: 'ignore' });
  const api = client(server.base, key);
  const id = await api.upload(path.join(dir, 'imu.csv'), 'name=one%20hour');
  const deadline = Date.now() + PROCESS_DEADLINE_MS;
  let s;
  do {
    await new Promise((r) => setTimeout(r, 500));
    s = await api.json(`/v1/sessions/${id}`);
  } while ((s.status === 'queued' || s.status === 'running') && Date.now() < deadline);
  assert.equal(s.status, 'done', JSON.stringify(s.error));
  assert.ok(s.metrics.samples >= HOUR_SAMPLES, `${s.metrics.samples} samples`);

  const { page, errors } = b;
  await signIn(page, server.base, key);
  const url = `${server.base}/#/session/${id}`;
  // The first open renders the trajectory on the server; the second finds it cached, and
  // the browser has the scripts.
  const cold = await open(page, url);
  const warm = await open(page, url);
  const view = await page.evaluate(() => ({
    drawn: window.pednavView.drawn, fetched: window.pednavView.points.length,
    every: window.pednavView.every, footfalls: window.pednavView.map.count('footfall'),
  }));
  console.log(`one-hour walk: ${s.metrics.samples} samples, ${s.metrics.steps} steps; fetched ${view.fetched} points ` +
    `(every ${view.every}), drew ${view.drawn} and ${view.footfalls} footfalls; open+draw cold ${cold.ms} ms ` +
    `(${cold.weight.transfer} B transferred, ${cold.weight.decoded} B decoded), warm ${warm.ms} ms ` +
    `(${warm.weight.transfer} B transferred); in the page (ms from navigation): cold ${JSON.stringify(cold.timings)}, ` +
    `warm ${JSON.stringify(warm.timings)}`);
  await shot(page, 'session-one-hour');
  const csv = await (await api.req(`/v1/sessions/${id}/trajectory.csv?every=1000000000`)).text();
  assert.equal(view.footfalls, csv.trim().split('\r\n').filter((r) => r.split(',')[3] === 'footfall').length,
    'every footfall is drawn');
  // What the page's speed rests on: at most MAX_FETCHED_POINTS fetched, fewer drawn.
  assert.ok(view.fetched <= MAX_FETCHED_POINTS, `${view.fetched} points fetched`);
  assert.ok(view.drawn < view.fetched, `${view.drawn} of ${view.fetched} drawn`);
  if (OPEN_BUDGET_MS !== null) {
    assert.ok(cold.ms < OPEN_BUDGET_MS, `cold open took ${cold.ms} ms`);
    assert.ok(warm.ms < OPEN_BUDGET_MS, `warm open took ${warm.ms} ms`);
  }
  assert.deepEqual(errors, []);
});
