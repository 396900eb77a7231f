// The real `pednav serve` (the release binary named by PEDNAV_BIN) on 127.0.0.1, port 0, with
// a fresh database; keys made by the real `pednav keys create`; Debian's Chromium, headless,
// with a fresh profile, driven by playwright-core.
'use strict';

const { spawn, execFileSync } = require('node:child_process');
const fs = require('node:fs');
const os = require('node:os');
const path = require('node:path');
const { chromium } = require('playwright-core');

const ROOT = path.resolve(__dirname, '..', '..');
const BIN = process.env.PEDNAV_BIN || path.join(ROOT, 'target', 'release', 'pednav');
const CHROMIUM = process.env.CHROMIUM || '/usr/bin/chromium';
const SHOTS = process.env.PEDNAV_SHOTS || path.join(ROOT, 'target', 'browser-shots');
const SHORT_WALK = path.join(ROOT, 'tests', 'data', 'xio', 'short_walk.csv');
/** How long the server may take to start, and a job to finish [ms]. */
const START_DEADLINE_MS = 20000;
const JOB_DEADLINE_MS = 120000;

/** Start `pednav serve` with `args`; resolves once it says where it listens. */
async function startServer(args = []) {
  const dir = fs.mkdtempSync(path.join(os.tmpdir(), 'pednav-browser-'));
  const db = path.join(dir, 'pednav.db');
  // PEDNAV_ASSETS_DIR: the page from a folder (working on it without a rebuild); CI runs the
  // embedded copy.
  const assets = process.env.PEDNAV_ASSETS_DIR ? ['--assets-dir', process.env.PEDNAV_ASSETS_DIR] : [];
  const child = spawn(BIN, ['serve', '--db', db, '--listen', '127.0.0.1:0', ...assets, ...args], {
    stdio: ['ignore', 'ignore', 'pipe'],
  });
  let log = '';
  const base = await new Promise((resolve, reject) => {
    const timer = setTimeout(() => reject(new Error(`serve did not start:\n${log}`)), START_DEADLINE_MS);
    child.stderr.on('data', (d) => {
      log += d;
      const m = log.match(/listening on (http:\/\/127\.0\.0\.1:\d+)/);
      if (m) { clearTimeout(timer); resolve(m[1]); }
    });
    child.on('exit', (code) => reject(new Error(`serve exited ${code}:\n${log}`)));
  });
  // `listening` is said before the database is opened: wait for /healthz, so that `keys
  // create` does not race the server's migrations.
  for (const deadline = Date.now() + START_DEADLINE_MS; ;) {
    const ok = await fetch(`${base}/healthz`).then((r) => r.ok, () => false);
    if (ok) break;
    if (Date.now() > deadline) throw new Error(`serve never became healthy:\n${log}`);
    await new Promise((r) => setTimeout(r, 50));
  }
  const key = (name) => execFileSync(BIN, ['keys', 'create', '--db', db, '--name', name])
    .toString().trim().split('\n').pop();
  return {
    base, dir, db, key,
    log: () => log,
    async stop() {
      child.kill('SIGTERM');
      await new Promise((r) => (child.exitCode !== null ? r() : child.on('exit', r)));
      fs.rmSync(dir, { recursive: true, force: true });
    },
  };
}

/** The API from the test's side (not through the page). */
function client(base, key) {
  const req = async (p, opts = {}) => {
    const resp = await fetch(base + p, Object.assign({}, opts, {
      headers: Object.assign({ Authorization: `Bearer ${key}` }, opts.headers || {}),
    }));
    return resp;
  };
  return {
    req,
    async json(p, opts) {
      const r = await req(p, opts);
      if (!r.ok) throw new Error(`${p}: ${r.status} ${await r.text()}`);
      return r.json();
    },
    async upload(file, query) {
      const r = await req(`/v1/sessions?${query}`, {
        method: 'POST', headers: { 'Content-Type': 'text/csv' }, body: fs.readFileSync(file),
      });
      if (r.status !== 202) throw new Error(`upload: ${r.status} ${await r.text()}`);
      return (await r.json()).id;
    },
    async wait(id) {
      const deadline = Date.now() + JOB_DEADLINE_MS;
      for (;;) {
        const s = await this.json(`/v1/sessions/${id}`);
        if (s.status === 'done' || s.status === 'failed') return s;
        if (Date.now() > deadline) throw new Error(`session ${id} still ${s.status}`);
        await new Promise((r) => setTimeout(r, 100));
      }
    },
  };
}

/** Headless Chromium with a fresh profile; one page. */
async function browser() {
  const profile = fs.mkdtempSync(path.join(os.tmpdir(), 'pednav-chromium-'));
  const context = await chromium.launchPersistentContext(profile, {
    executablePath: CHROMIUM,
    headless: true,
    viewport: { width: 1280, height: 900 },
    // headless: true gives --headless. This machine's network is closed: without the
    // background-networking flags Chromium's own connections are refused, many at a time.
    args: ['--no-sandbox', '--disable-gpu', '--disable-quic', '--no-first-run',
      '--disable-background-networking', '--disable-component-update', '--disable-sync'],
  });
  const page = context.pages()[0] || await context.newPage();
  const errors = [];
  page.on('pageerror', (e) => errors.push(String(e)));
  return {
    page, errors,
    async close() {
      await context.close();
      fs.rmSync(profile, { recursive: true, force: true });
    },
  };
}

/** Sign in through the form, as a user pastes a key. */
async function signIn(page, base, key) {
  await page.goto(`${base}/`);
  await page.fill('#key', key);
  await page.click('#signin button[type=submit]');
  await page.waitForSelector('body[data-page=sessions] #sessions');
}

async function shot(page, name) {
  fs.mkdirSync(SHOTS, { recursive: true });
  const file = path.join(SHOTS, `${name}.png`);
  await page.screenshot({ path: file, fullPage: true });
  return file;
}

/** The drawn-track rule of assets/map.js, written again here: a point is kept when it is at
 * least `spacing` metres from the last kept one, and the first and last always. */
function thinnedCount(points, spacing) {
  if (points.length < 2) return points.length;
  let n = 1, last = points[0];
  for (let i = 1; i < points.length - 1; i++) {
    if (Math.hypot(points[i].north - last.north, points[i].east - last.east) >= spacing) { n++; last = points[i]; }
  }
  return n + 1;
}

module.exports = { startServer, client, browser, signIn, shot, thinnedCount, BIN, ROOT, SHORT_WALK };
