// Opens one page of a running `pednav serve` in headless Chromium (the harness's flags, a
// fresh profile), waits until it has drawn, and exits: for timing a page from outside, as a
// whole process (e.g. `/usr/bin/time -v node tests/browser/open-page.js …`), against the
// same command on the sessions page to take Chromium's own start out.
// Usage: node open-page.js BASE KEY session ID | node open-page.js BASE KEY sessions
'use strict';

const { browser } = require('./harness');

async function main() {
  const [base, key, page, id] = process.argv.slice(2);
  if (!base || !key || !['session', 'sessions'].includes(page) || (page === 'session' && !id)) {
    throw new Error('usage: open-page.js BASE KEY session ID | open-page.js BASE KEY sessions');
  }
  const b = await browser();
  try {
    // Signed in as the form does it: the key in the tab's sessionStorage.
    await b.page.addInitScript((k) => sessionStorage.setItem('pednav.key', k), key);
    if (page === 'session') {
      await b.page.goto(`${base}/#/session/${id}`);
      await b.page.waitForSelector('body[data-drawn]');
      await b.page.waitForSelector('#plot-bias .u-wrap');
    } else {
      await b.page.goto(`${base}/#/`);
      await b.page.waitForSelector('#sessions table, #sessions p');
    }
    if (b.errors.length) throw new Error(b.errors.join('\n'));
  } finally {
    await b.close();
  }
}

main().catch((e) => { console.error(e.message); process.exit(1); });
