// A small, independent reader of LCM log files and of draw_t's leading fields, for tensorhap-viz's tests: it shares
// no code with the gateway, so the tests compare the gateway's output against a second decoding of the same bytes.
// lcm-logger's format: per event, big-endian: u32 sync 0xEDA1DA01, i64 event number, i64 timestamp (µs), u32
// channel length, u32 data length, the channel, the data. draw_t's encoding (lcm-gen): an 8-byte fingerprint, then
// its fields in order, big-endian: utime, generation (i64), load_seq (i32), tick, t_ns (i64), x_device_m[3],
// f_model_N[3], f_out_N[3], f_out_scene_N[3] (f64), ...
import fs from 'node:fs';

export function readDraws(file) {
  const b = fs.readFileSync(file);
  const draws = new Map();
  const channels = {};
  let off = 0, events = 0;
  while (off + 28 <= b.length) {
    if (b.readUInt32BE(off) !== 0xeda1da01) throw new Error(`${file}: bad sync word at byte ${off}`);
    const clen = b.readUInt32BE(off + 20), dlen = b.readUInt32BE(off + 24);
    const channel = b.toString('latin1', off + 28, off + 28 + clen);
    const d = off + 28 + clen;
    if (d + dlen > b.length) break;  // a file still being written: its last event is not complete yet
    channels[channel] = (channels[channel] ?? 0) + 1;
    if (channel === 'TENSORHAP_DRAW') {
      const p = d + 8;
      const tick = Number(b.readBigInt64BE(p + 20));
      draws.set(tick, {
        utime: Number(b.readBigInt64BE(p)),
        generation: b.readBigInt64BE(p + 8).toString(),
        t_ns: b.readBigInt64BE(p + 28).toString(),
        f_out_N: [0, 1, 2].map((k) => b.readDoubleBE(p + 36 + 48 + 8 * k)),
        f_out_scene_N: [0, 1, 2].map((k) => b.readDoubleBE(p + 36 + 72 + 8 * k)),
      });
    }
    events++;
    off = d + dlen;
  }
  return { draws, events, channels };
}

export function percentile(xs, q) {
  const s = [...xs].sort((a, b) => a - b);
  return s.length ? s[Math.min(s.length - 1, Math.floor(q * s.length))] : NaN;
}
