// A plain WebSocket client of tensorhap-viz (no browser), for the udpm test: collects what the gateway sends for
// --seconds, checks it (--expect-log FILE: every draw's f_out_N equals that log's for its tick, decoded by
// lcm_log.mjs), and prints the latency of each stage it can see:
//   publisher -> gateway   gw_utime - draw_t.utime       (live publishers only: a replayed log's utime is old)
//   gateway -> this client receive time - gw_utime
// Times are the wall clock of this machine. Needs node's WebSocket (node 22, or node 20 --experimental-websocket).
//   node --experimental-websocket viz_ws_probe.mjs --port P --seconds S [--expect-log FILE] [--live] [--out JSON]
//        [--source lcm|log] [--min-draw-rate N]
import fs from 'node:fs';
import { parseArgs } from 'node:util';

import { percentile, readDraws } from './lcm_log.mjs';

const { values: opt } = parseArgs({
  options: { port: { type: 'string' }, seconds: { type: 'string', default: '5' }, 'expect-log': { type: 'string' },
    live: { type: 'boolean', default: false }, out: { type: 'string' }, source: { type: 'string', default: 'lcm' },
    'min-draw-rate': { type: 'string', default: '0' } },
});
const nowUs = () => (performance.timeOrigin + performance.now()) * 1000;
let passed = 0, failed = 0;
const check = (ok, what) => { if (ok) passed++; else failed++; console.log(`${ok ? 'ok  ' : 'FAIL'} ${what}`); };

const got = { hello: null, loads: 0, rests: new Set(), disps: 0, draws: [] };
const ws = new WebSocket(`ws://127.0.0.1:${opt.port}/ws`, 'tensorhap-viz');
ws.binaryType = 'arraybuffer';
ws.onmessage = (ev) => {
  const t = nowUs();
  if (typeof ev.data === 'string') {
    const m = JSON.parse(ev.data);
    if (m.type === 'hello') got.hello = m;
    else if (m.type === 'load') got.loads++;
    else if (m.type === 'draw') got.draws.push({ tick: m.tick, utime: m.utime, gw_utime: m.gw_utime, recv_us: t,
      f_out_N: m.f_out_N, replay: m.replay });
    return;
  }
  const tag = new TextDecoder().decode(new Uint8Array(ev.data, 0, 4));
  const n = new DataView(ev.data).getUint32(4, true);
  const head = JSON.parse(new TextDecoder().decode(new Uint8Array(ev.data, 8, n)));
  if (tag === 'REST') got.rests.add(head.patch);
  else if (tag === 'DISP') got.disps++;
};
const opened = new Promise((resolve, reject) => { ws.onopen = resolve; ws.onerror = reject; });
await opened;
const connectedUs = nowUs();
await new Promise((r) => setTimeout(r, Number(opt.seconds) * 1000));
ws.close();

check(got.hello?.source === opt.source, `hello: source ${got.hello?.source}, ${got.hello?.name}`);
check(got.loads >= 1 && got.rests.size === 4, `load (${got.loads}) and all 4 rest patches (${got.rests.size})`);
check(got.draws.length > 60 && got.disps > 10, `${got.draws.length} draws, ${got.disps} displacement frames`);
check(got.draws.every((d) => d.replay === (opt.source === 'log')), `draws marked replay=${opt.source === 'log'}`);
const rate = got.draws.length / Number(opt.seconds);
check(rate >= Number(opt['min-draw-rate']), `${rate.toFixed(1)} draws/s (at least ${opt['min-draw-rate']})`);
if (opt['expect-log']) {
  const { draws } = readDraws(opt['expect-log']);
  const bad = got.draws.filter((d) => {
    const l = draws.get(d.tick);
    return !l || l.f_out_N.some((v, k) => v !== d.f_out_N[k]) || l.utime !== d.utime;
  });
  check(bad.length === 0, `every draw's f_out_N and utime equal the log's for its tick (${bad.length} differ)`);
}
// Latency over the draws that arrived while connected: the first one may be the cache's, from long before.
const fresh = got.draws.filter((d) => d.gw_utime >= connectedUs && (!opt.live || d.utime >= connectedUs));
const gwToClient = fresh.map((d) => (d.recv_us - d.gw_utime) / 1000);
const line = (name, xs) => `${name}: p50 ${percentile(xs, 0.5).toFixed(2)} ms, p99 ${percentile(xs, 0.99).toFixed(2)} ` +
  `ms, max ${Math.max(...xs).toFixed(2)} ms`;
console.log(`latency over ${fresh.length} draws`);
console.log(line('gateway -> client', gwToClient));
if (opt.live) {
  const pubToGw = fresh.map((d) => (d.gw_utime - d.utime) / 1000);
  const pubToClient = fresh.map((d) => (d.recv_us - d.utime) / 1000);
  console.log(line('publisher -> gateway (udpm)', pubToGw));
  console.log(line('publisher -> client', pubToClient));
  check(percentile(pubToClient, 0.5) < 1000, 'live draws arrive (median publisher -> client under 1 s)');
}
if (opt.out) fs.writeFileSync(opt.out, JSON.stringify(got.draws));
console.log(`${passed} passed, ${failed} failed`);
process.exit(failed ? 1 : 0);
