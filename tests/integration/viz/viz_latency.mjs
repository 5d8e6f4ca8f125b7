// End-to-end latency, a tick's draw_t to the browser frame that shows it, with a live publisher: opens the page of a
// running tensorhap-viz (--lcm-url) in headless Chromium, waits --seconds, and prints percentiles of each stage from
// window.tensorhapViz.latency (wall-clock µs, one machine):
//   publisher -> gateway     gw_utime - utime          (LCM transport)
//   gateway -> page          received_us - gw_utime    (WebSocket)
//   page -> rendered         rendered_us - received_us (waiting for the animation frame + drawing)
//   publisher -> rendered    rendered_us - utime       (the end-to-end figure)
// Run by viz_latency.sh (in a private network namespace, with tensorhap-viz-mklog --publish as the publisher); a
// real bridge publishing draw_t.utime at the tick works the same.
//   node viz_latency.mjs --url http://127.0.0.1:PORT/ --node-modules DIR [--chromium /usr/bin/chromium]
//                        [--seconds 8] [--out FILE.json]
import fs from 'node:fs';
import path from 'node:path';
import { pathToFileURL } from 'node:url';
import { parseArgs } from 'node:util';

import { percentile } from './lcm_log.mjs';

const { values: opt } = parseArgs({
  options: { url: { type: 'string' }, 'node-modules': { type: 'string' }, chromium: { type: 'string',
    default: '/usr/bin/chromium' }, seconds: { type: 'string', default: '8' }, out: { type: 'string' } },
});
const { chromium } = await import(pathToFileURL(path.join(opt['node-modules'], 'playwright-core', 'index.mjs')).href);
const browser = await chromium.launch({
  executablePath: opt.chromium,
  args: ['--no-sandbox', '--disable-quic', '--no-first-run', '--disable-background-networking',
    '--disable-component-update', '--disable-sync', '--use-angle=swiftshader', '--enable-unsafe-swiftshader',
    '--ignore-gpu-blocklist', ...(process.env.VIZ_CHROMIUM_FLAGS ?? '').split(' ').filter(Boolean)],
});
try {
  const page = await browser.newPage({ viewport: { width: 1280, height: 800 } });
  await page.goto(opt.url);
  await page.waitForFunction(() => window.tensorhapViz?.connected, null, { timeout: 15000 });
  const fromUs = Date.now() * 1000;
  await new Promise((r) => setTimeout(r, Number(opt.seconds) * 1000));
  const all = await page.evaluate(() => window.tensorhapViz.latency);
  const lat = all.filter((l) => l.utime >= fromUs);  // live draws only (not the cache's last one)
  if (opt.out) fs.writeFileSync(opt.out, JSON.stringify(lat));
  const stage = (name, f) => {
    const xs = lat.map(f).map((us) => us / 1000);
    console.log(`${name.padEnd(24)} p50 ${percentile(xs, 0.5).toFixed(2)} ms  p90 ${percentile(xs, 0.9).toFixed(2)} ms  ` +
      `p99 ${percentile(xs, 0.99).toFixed(2)} ms  max ${Math.max(...xs).toFixed(2)} ms`);
  };
  console.log(`${lat.length} draws rendered in ${opt.seconds} s`);
  stage('publisher -> gateway', (l) => l.gw_utime - l.utime);
  stage('gateway -> page', (l) => l.received_us - l.gw_utime);
  stage('page -> rendered', (l) => l.rendered_us - l.received_us);
  stage('publisher -> rendered', (l) => l.rendered_us - l.utime);
  if (lat.length === 0) process.exitCode = 1;
} finally {
  await browser.close();
}
