// The live page follows a walk streamed by the real `pednav replay`: it appears, grows and
// ends.
'use strict';

const { test, before, after } = require('node:test');
const assert = require('node:assert/strict');
const { spawn } = require('node:child_process');
const { startServer, client, browser, signIn, shot, BIN, SHORT_WALK } = require('./harness');

/** Walk time per wall-clock time for the replay: the x-io walk (64 s) then takes ~32 s,
 * long enough to see the trail grow, drop the connection and see it come back. */
const SPEED = 2;

let server, key, b;
before(async () => {
  server = await startServer();
  key = server.key('alice');
  b = await browser();
});
after(async () => {
  if (b) await b.close();
  if (server) await server.stop();
});

test('a live walk appears, grows, survives a dropped connection and ends', async () => {
  const { page, errors } = b;
  // Keep every WebSocket the page opens, so that the test can drop one as a network would.
  await page.addInitScript(() => {
    const Real = window.WebSocket;
    window.testSockets = [];
    window.WebSocket = class extends Real {
      constructor(...args) { super(...args); window.testSockets.push(this); }
    };
  });
  await signIn(page, server.base, key);
  const replay = spawn(BIN, ['replay', SHORT_WALK, '--url', server.base.replace('http', 'ws'),
    '--key', key, '--speed', String(SPEED)], { stdio: ['ignore', 'ignore', 'pipe'] });
  let log = '';
  replay.stderr.on('data', (d) => { log += d; });
  const exited = new Promise((r) => replay.on('exit', r));
  try {
    // The walk shows in the list as live, with a link to watch it.
    await page.waitForSelector('#sessions tr[data-status=live] a[href^="#/live/"]', { timeout: 20000 });
    await shot(page, 'sessions-live');
    await page.click('#sessions tr[data-status=live] a[href^="#/live/"]');
    await page.waitForSelector('main[data-positions]');
    const count = () => page.evaluate(() => window.pednavLive.positions);
    const first = await count();
    await page.waitForFunction((n) => window.pednavLive.positions > n + 20, first, { timeout: 30000 });
    // Both in one evaluate: positions keep arriving between two calls into the page.
    const [later, drawn] = await page.evaluate(
      () => [window.pednavLive.positions, window.pednavLive.trail.getLatLngs().length]);
    assert.ok(later > first, `${first} -> ${later}`);
    assert.equal(drawn, later);
    await shot(page, 'live');

    // A drop: the page says so, takes a new ticket, reconnects, and the positions the
    // server sends again are not drawn twice (checked at the end against replay's count).
    assert.equal(await page.evaluate(() => window.testSockets.length), 1);
    await page.evaluate(() => window.testSockets[0].close());
    await page.waitForFunction(() => /reconnecting/.test(document.querySelector('#conn').textContent));
    await page.waitForFunction(() => window.testSockets.length === 2
      && document.querySelector('#conn').textContent === 'connected', null, { timeout: 10000 });
    const afterDrop = await count();
    await page.waitForFunction((n) => window.pednavLive.positions > n + 5, afterDrop, { timeout: 30000 });
    await page.waitForSelector('main[data-ended]', { timeout: 60000 });
    assert.equal(await exited, 0, log);
    assert.equal(await page.textContent('#conn'), 'the walk has ended');
    // Every position the server sent is on the trail: as many as replay heard.
    const heard = log.match(/(\d+) positions/);
    assert.ok(heard, log);
    assert.equal(await count(), Number(heard[1]));
    await shot(page, 'live-ended');
    assert.deepEqual(errors, []);
  } finally {
    replay.kill();
  }
});
