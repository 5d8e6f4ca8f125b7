// tensorhap-viz in a real browser: headless Chromium (Debian's /usr/bin/chromium, driven by playwright-core) loads
// the page from a tensorhap-viz that replays a log written by tensorhap-viz-mklog, then checks
//   (a) the WebGL canvas shows the organ: a substantial area of organ-coloured pixels, distinct from the background,
//       with both ends of the displacement colour scale present while the probe presses;
//   (b) the force on the page is the log's: for the draw the page says it rendered (window.tensorhapViz.last.tick),
//       the DOM's |f|, fx, fy, fz equal the log's draw_t.f_out_N (decoded here by this file's own LCM reader, not
//       the gateway's) within the display's rounding (4 decimals), and utime matches;
//   (c) a browser that connects late gets the whole picture at once (load, every patch, a draw) from the cache;
//   (d) a latched fault in the log shows the fault banner with its text, and the force drops to zero;
// and keeps screenshots (viz.png, viz-fault.png) and the latency samples in --out. Prints gateway -> rendered
// latency percentiles (in replay, draw_t.utime is from the past, so the gateway's reception time is the start).
//
//   node viz_browser_test.mjs --viz BIN --mklog BIN --chromium /usr/bin/chromium --node-modules DIR --out DIR
import { execFileSync, spawn } from 'node:child_process';
import fs from 'node:fs';
import net from 'node:net';
import path from 'node:path';
import { pathToFileURL } from 'node:url';
import { parseArgs } from 'node:util';

import { percentile, readDraws } from './lcm_log.mjs';
import { analyseCanvas, chromiumArgs, readPage } from './page_checks.mjs';

const { values: opt } = parseArgs({
  options: {
    viz: { type: 'string' }, mklog: { type: 'string' }, chromium: { type: 'string', default: '/usr/bin/chromium' },
    'node-modules': { type: 'string' }, out: { type: 'string' }, keep: { type: 'boolean', default: false },
  },
});
for (const k of ['viz', 'mklog', 'node-modules', 'out'])
  if (!opt[k]) { console.error(`viz_browser_test: --${k} is required`); process.exit(2); }

let passed = 0, failed = 0;
function check(ok, what, detail = '') {
  if (ok) { passed++; console.log(`ok   ${what}`); }
  else { failed++; console.log(`FAIL ${what}${detail ? `: ${detail}` : ''}`); }
}

const freePort = () => new Promise((resolve, reject) => {
  const s = net.createServer();
  s.once('error', reject);
  s.listen(0, '127.0.0.1', () => { const { port } = s.address(); s.close(() => resolve(port)); });
});
const sleep = (ms) => new Promise((r) => setTimeout(r, ms));

async function waitHttp(url, ms) {
  const end = Date.now() + ms;
  for (;;) {
    try { const r = await fetch(url); if (r.ok) return; } catch { /* not up yet */ }
    if (Date.now() > end) throw new Error(`${url} did not answer within ${ms} ms`);
    await sleep(100);
  }
}

// ---------------------------------------------------------------------------------------------------- the run
fs.mkdirSync(opt.out, { recursive: true });
const logFile = path.join(opt.out, 'viz.lcm');
execFileSync(opt.mklog, ['--out', logFile, '--fault-at', '9.3'], { stdio: 'inherit' });
const { draws, events } = readDraws(logFile);
const peak_N = Math.max(...[...draws.values()].map((d) => Math.hypot(...d.f_out_N)));
check(draws.size === 600 && events > 600 && peak_N > 0.01,
  `test log read independently: ${events} events, ${draws.size} draws, peak ${peak_N.toFixed(4)} N`);

const port = await freePort();
const base = `http://127.0.0.1:${port}/${process.env.VIZ_QUERY ?? ''}`;
// --loop: the press and the fault come round every 10 s, so a slow browser start cannot miss them.
const viz = spawn(opt.viz, ['--log', logFile, '--loop', '--port', String(port)], { stdio: ['ignore', 'pipe', 'pipe'] });
let vizErr = '';
viz.stderr.on('data', (d) => { vizErr += d; });
const vizExit = new Promise((resolve) => viz.on('exit', (code, signal) => resolve({ code, signal })));

const { chromium } = await import(pathToFileURL(path.join(opt['node-modules'], 'playwright-core', 'index.mjs')).href);
let browser = null;
try {
  await waitHttp(base, 10000);
  browser = await chromium.launch({
    executablePath: opt.chromium,
    args: chromiumArgs,
  });
  const page = await browser.newPage({ viewport: { width: 1280, height: 800 } });
  const pageErrors = [];
  page.on('pageerror', (e) => pageErrors.push(String(e)));
  page.on('console', (m) => { if (m.type() === 'error') pageErrors.push(m.text()); });
  await page.goto(base);

  // The press: wait for a rendered draw with more than 80% of the log's peak force and the whole surface there.
  const threshold = 0.8 * peak_N;
  await page.waitForFunction((threshold) => {
    const v = window.tensorhapViz;
    // in the hold (ticks 3500..6500 of each 10 s pass), having seen the press from its start (for the screenshot)
    return v && v.patches === 4 && v.last && v.last.magnitude_N > threshold && v.last.replay === true &&
      v.last.tick >= 4500 && v.draws_received >= 250;
  }, threshold, { timeout: 30000 });
  const s = await page.evaluate(readPage);
  const px = await page.evaluate(analyseCanvas);
  await page.screenshot({ path: path.join(opt.out, 'viz.png') });  // a few frames later than `s`: slow here
  // What the pixel check saw: the WebGL canvas as read back.
  fs.writeFileSync(path.join(opt.out, 'viz-canvas.png'), Buffer.from(px.png.split(',')[1], 'base64'));

  // (a) the organ on the canvas
  check(px.organ > 0.08, `canvas shows the organ: ${(100 * px.organ).toFixed(1)}% organ-coloured pixels ` +
    `(${px.width}x${px.height}, ${(100 * px.background).toFixed(1)}% background)`);
  check(px.background > 0.2, 'and the background is still visible around it');
  check(px.warm > 0.0003 && px.cool > 0.02, `coloured by displacement: ${(100 * px.warm).toFixed(2)}% warm ` +
    `(indented), ${(100 * px.cool).toFixed(1)}% cool (at rest)`);

  // (b) the displayed force is the log's, for the draw the page rendered
  const logged = draws.get(s.last.tick);
  check(logged !== undefined, `rendered draw tick ${s.last.tick} is in the log`);
  if (logged) {
    check(logged.utime === s.last.utime, `its utime matches (${s.last.utime})`);
    check(s.dom.tick === String(s.last.tick), `the page shows tick ${s.dom.tick}`);
    const f = logged.f_out_N;
    const want = { mag: Math.hypot(...f), x: f[0], y: f[1], z: f[2] };
    for (const k of ['mag', 'x', 'y', 'z']) {
      const shown = Number.parseFloat(s.dom[k]);
      check(Math.abs(shown - want[k]) <= 0.00005 + 1e-12, `displayed ${k === 'mag' ? '|f|' : `f${k}`} = ${s.dom[k]} N ` +
        `vs the log's ${want[k].toFixed(6)} N`);
    }
  }
  check(s.load && s.load.generation === logged?.generation, `64-bit generation carried exactly (${s.load?.generation})`);

  // Latency, gateway reception -> rendered, over 3 quiet seconds (no other page, no screenshot): the figure for
  // this machine's headless, software-rendered (SwiftShader) Chromium; a real GPU renders far faster.
  const quietFromUs = Date.now() * 1000;
  await sleep(3000);
  const perf = await page.evaluate(() => ({ latency: window.tensorhapViz.latency, render_ms: window.tensorhapViz.render_ms,
    plot_ms: window.tensorhapViz.plot_ms }));
  const lat = perf.latency.filter((l) => l.rendered_us >= quietFromUs);
  console.log(`frame cost: renderer.render ${perf.render_ms.toFixed(1)} ms, plot ${perf.plot_ms.toFixed(1)} ms (running means)`);
  const gwToRender = lat.map((l) => (l.rendered_us - l.gw_utime) / 1000);
  const rxToRender = lat.map((l) => (l.rendered_us - l.received_us) / 1000);
  fs.writeFileSync(path.join(opt.out, 'viz-latency.json'), JSON.stringify(lat));
  console.log(`latency over ${lat.length} draws rendered in 3 s, gateway receive -> rendered: p50 ` +
    `${percentile(gwToRender, 0.5).toFixed(1)} ms, p99 ${percentile(gwToRender, 0.99).toFixed(1)} ms, max ` +
    `${Math.max(...gwToRender).toFixed(1)} ms; page receive -> rendered p50 ${percentile(rxToRender, 0.5).toFixed(1)} ms`);
  // Only that samples exist: the rate of a software renderer on a shared 2-core machine is no pass criterion.
  check(lat.length >= 5, `latency samples recorded per rendered draw (${lat.length})`);

  // (c) a late browser gets the whole picture from the gateway's cache at once
  const late = await browser.newPage({ viewport: { width: 800, height: 600 } });
  const t0 = Date.now();
  await late.goto(base);
  const tLoaded = Date.now() - t0;
  await late.waitForFunction(() => window.tensorhapViz?.connected, null, { timeout: 10000 });
  const tConnected = Date.now() - t0;
  await late.waitForFunction(() => window.tensorhapViz?.patches === 4 && window.tensorhapViz.last, null,
    { timeout: 10000 });
  const ls = await late.evaluate(readPage);
  check(ls.patches === 4 && ls.load?.num_patches === 4 && ls.hello?.source === 'log',
    `a late browser has the load and all 4 patches after ${Date.now() - t0} ms (page loaded ${tLoaded} ms, ` +
    `connected ${tConnected} ms)`);
  await late.close();

  // (d) the fault near the end of the log
  await page.waitForFunction(() => !document.getElementById('fault').hidden, null, { timeout: 30000 });
  const fs2 = await page.evaluate(readPage);
  check(/FAULT: workspace/.test(fs2.fault.text), `fault banner: "${fs2.fault.text}"`);
  check(fs2.dom.mag === '0.0000', `force on the hand is zero under the fault (${fs2.dom.mag} N)`);
  await page.screenshot({ path: path.join(opt.out, 'viz-fault.png') });

  check(pageErrors.length === 0, 'no errors in the page', pageErrors.join(' | '));
} catch (e) {
  check(false, 'browser run', e.stack || String(e));
} finally {
  if (browser) await browser.close();
  viz.kill('SIGTERM');
  const { code } = await vizExit;
  check(code === 0, `tensorhap-viz exits 0 on SIGTERM (${code})`, vizErr);
  check(/0 undecodable/.test(vizErr), 'the gateway decoded every message', vizErr.trim().split('\n').pop());
}
console.log(`screenshots: ${path.join(opt.out, 'viz.png')}, ${path.join(opt.out, 'viz-fault.png')}`);
console.log(`${passed} passed, ${failed} failed`);
process.exit(failed ? 1 : 0);
