// The browser side of viz_e2e_test.sh: a live session (tensorhapd -> tensorhap-bridge -> udpm -> tensorhap-viz) in
// headless Chromium, checked against lcm-logger's recording of the same LCM traffic:
//   (a) the canvas shows the organ, coloured by displacement, while the probe presses;
//   (b) the force the page shows, for the draw it rendered, is the recording's draw_t.f_out_N for that tick;
//   (c) end-to-end latency, from the tick (draw_t.t_ns, the daemon's CLOCK_MONOTONIC, turned into wall-clock time
//       with this process's own clock pair: one machine) to the browser frame that showed it, with its stages;
//   (d) the page logs no errors;
// and keeps the page as e2e.png and the latency samples as e2e-latency.json in --out.
//   node viz_e2e_test.mjs --url http://127.0.0.1:PORT/ --node-modules DIR --log session.lcm --out DIR
//                         --daemon-out DIR [--chromium /usr/bin/chromium]
import fs from 'node:fs';
import path from 'node:path';
import { pathToFileURL } from 'node:url';
import { parseArgs } from 'node:util';

import { percentile, readDraws } from './lcm_log.mjs';
import { analyseCanvas, chromiumArgs, readPage } from './page_checks.mjs';

const { values: opt } = parseArgs({
  options: { url: { type: 'string' }, 'node-modules': { type: 'string' }, log: { type: 'string' },
    out: { type: 'string' }, 'daemon-out': { type: 'string' }, chromium: { type: 'string', default: '/usr/bin/chromium' } },
});
for (const k of ['url', 'node-modules', 'log', 'out', 'daemon-out'])
  if (!opt[k]) { console.error(`viz_e2e_test: --${k} is required`); process.exit(2); }

let passed = 0, failed = 0;
function check(ok, what, detail = '') {
  if (ok) { passed++; console.log(`ok   ${what}`); }
  else { failed++; console.log(`FAIL ${what}${detail ? `: ${detail}` : ''}`); }
}
const sleep = (ms) => new Promise((r) => setTimeout(r, ms));
// CLOCK_MONOTONIC (process.hrtime on Linux) to wall-clock µs, measured here: the daemon's t_ns is on the same clock.
const monoToWallUs = () => {
  const w0 = Date.now() * 1000, m = Number(process.hrtime.bigint() / 1000n), w1 = Date.now() * 1000;
  return (w0 + w1) / 2 - m;
};

const { chromium } = await import(pathToFileURL(path.join(opt['node-modules'], 'playwright-core', 'index.mjs')).href);
const browser = await chromium.launch({ executablePath: opt.chromium, args: chromiumArgs });
let s = null;
try {
  const page = await browser.newPage({ viewport: { width: 1280, height: 800 } });
  const pageErrors = [];
  page.on('pageerror', (e) => pageErrors.push(String(e)));
  page.on('console', (m) => { if (m.type() === 'error') pageErrors.push(m.text()); });
  await page.goto(opt.url);
  // The press: a rendered draw with a live device, more than 30 mN on the hand (the demo reaches ~0.1 N) and a dent
  // that reaches the warm end of the colour map (vertices above 3/4 of its scale).
  await page.waitForFunction(() => {
    const v = window.tensorhapViz;
    return v && v.load && v.patches === v.load.num_patches && v.last && v.last.magnitude_N > 0.03 && v.colours &&
      v.colours.warm > 0;
  }, null, { timeout: 30000 });
  const fromUs = Date.now() * 1000;
  s = await page.evaluate(readPage);
  const px = await page.evaluate(analyseCanvas);
  await page.screenshot({ path: path.join(opt.out, 'e2e.png') });
  // The live organ moves as a whole on its springs, so most of it is a pale colour of the map: count everything
  // that is not background (the organ and the tool), and the dent's warm colours apart.
  check(px.background < 0.85 && px.background > 0.2, `canvas shows the organ: ${(100 * (1 - px.background)).toFixed(1)}% ` +
    `of the view is not background (${(100 * px.organ).toFixed(1)}% saturated map colours)`);
  // How much of each end of the map there is depends on the moment: the organ hangs on springs and moves as a whole,
  // so a deep press can leave little of it near zero. The page reports, for the frame it rendered, the share of
  // vertices in the cool (< 1/4 of the scale) and warm (> 3/4) ends; each end the data has must be on the canvas.
  const c = px.colours;
  check(c && c.warm > 0 && px.warm > 0.0002 && (c.cool < 0.1 || px.cool > 0.002),
    `coloured by displacement: ${(100 * px.warm).toFixed(2)}% of the view warm (indented), ${(100 * px.cool).toFixed(2)}% ` +
    `cool (at rest); the frame's vertices: ${c ? (100 * c.warm).toFixed(1) : '-'}% warm, ` +
    `${c ? (100 * c.cool).toFixed(1) : '-'}% cool (scale ${c ? (c.scale_m * 1e3).toPrecision(2) : '-'} mm)` +
    (c && c.cool < 0.1 ? '; the cool end is not checked: under 10% of the vertices are in it' : ''));

  // (c) latency over 2 s of the live session
  await sleep(2000);
  const offset = monoToWallUs();
  const lat = (await page.evaluate(() => window.tensorhapViz.latency)).filter((l) => l.rendered_us >= fromUs);
  fs.writeFileSync(path.join(opt.out, 'e2e-latency.json'), JSON.stringify({ mono_to_wall_us: offset, samples: lat }));
  const ms = (f) => lat.map(f).map((us) => us / 1000);
  const tickWall = (l) => Number(BigInt(l.t_ns) / 1000n) + offset;
  const row = (name, xs) => `${name.padEnd(22)} p50 ${percentile(xs, 0.5).toFixed(1)} ms, p99 ` +
    `${percentile(xs, 0.99).toFixed(1)} ms, max ${Math.max(...xs).toFixed(1)} ms`;
  console.log(`latency over ${lat.length} rendered draws:`);
  console.log('  ' + row('tick -> bridge publish', ms((l) => l.utime - tickWall(l))));
  console.log('  ' + row('bridge -> gateway', ms((l) => l.gw_utime - l.utime)));
  console.log('  ' + row('gateway -> page', ms((l) => l.received_us - l.gw_utime)));
  console.log('  ' + row('page -> rendered', ms((l) => l.rendered_us - l.received_us)));
  console.log('  ' + row('tick -> rendered', ms((l) => l.rendered_us - tickWall(l))));
  const e2e = ms((l) => l.rendered_us - tickWall(l));
  check(lat.length >= 5 && e2e.every((x) => x >= 0), `${lat.length} latency samples, every tick before its frame`);
  check(pageErrors.length === 0, 'no errors in the page', pageErrors.join(' | '));
} catch (e) {
  check(false, 'live browser run', e.stack || String(e));
} finally {
  await browser.close();
}

// (b) against the recording, once the session is over (the daemon's summary) and the logger has flushed
const summary = path.join(opt['daemon-out'], 'summary.json');
for (let i = 0; i < 300 && !fs.existsSync(summary); i++) await sleep(100);
await sleep(1000);
const { draws, channels } = readDraws(opt.log);
check(['TENSORHAP_LOAD', 'TENSORHAP_SURFACE_REST', 'TENSORHAP_DRAW', 'TENSORHAP_SURFACE'].every((c) => channels[c] > 0),
  `the recording has the four channels (${JSON.stringify(channels)})`);
const logged = s ? draws.get(s.last.tick) : undefined;
check(logged !== undefined, `the rendered draw (tick ${s?.last.tick}) is in the recording`);
if (logged) {
  check(logged.utime === s.last.utime, `its utime matches (${s.last.utime})`);
  const f = logged.f_out_N, want = { mag: Math.hypot(...f), x: f[0], y: f[1], z: f[2] };
  for (const k of ['mag', 'x', 'y', 'z']) {
    const shown = Number.parseFloat(s.dom[k]);
    check(Math.abs(shown - want[k]) <= 0.00005 + 1e-12,
      `displayed ${k === 'mag' ? '|f|' : `f${k}`} = ${s.dom[k]} N vs the recording's ${want[k].toFixed(6)} N`);
  }
  const fs_ = logged.f_out_scene_N;
  check(Math.abs(Math.hypot(...fs_) - want.mag) <= 1e-9 * Math.max(1, want.mag),
    `the scene-frame force (the arrow) has the same magnitude (${Math.hypot(...fs_).toFixed(6)} N)`);
}
console.log(`screenshot: ${path.join(opt.out, 'e2e.png')}`);
console.log(`${passed} passed, ${failed} failed`);
process.exit(failed ? 1 : 0);
