// The force-vs-time strip chart: |f| and the three components of f_out_N over the last `windowS` seconds, on a
// plain 2D canvas (no library: a few hundred line segments per frame).
export class ForcePlot {
  constructor(canvas, windowS = 10) {
    this.canvas = canvas;
    this.ctx = canvas.getContext('2d');
    this.windowS = windowS;
    this.samples = [];  // {t, f: [x, y, z], m}
    const css = getComputedStyle(document.documentElement);
    this.colors = ['--x', '--y', '--z', '--mag'].map((v) => css.getPropertyValue(v).trim() || '#fff');
  }

  clear() { this.samples = []; }

  // t_s: the daemon's tick time; a jump backwards (log looped, daemon restarted) starts the chart over.
  push(t_s, f) {
    const last = this.samples[this.samples.length - 1];
    if (last && t_s < last.t) this.clear();
    this.samples.push({ t: t_s, f, m: Math.hypot(f[0], f[1], f[2]) });
    const t0 = t_s - this.windowS;
    let drop = 0;
    while (drop < this.samples.length && this.samples[drop].t < t0) drop++;
    if (drop > 0) this.samples.splice(0, drop);
  }

  draw() {
    const c = this.canvas;
    const dpr = window.devicePixelRatio || 1;
    const w = Math.max(1, Math.round(c.clientWidth * dpr));
    const h = Math.max(1, Math.round(c.clientHeight * dpr));
    if (c.width !== w || c.height !== h) { c.width = w; c.height = h; }
    const g = this.ctx;
    g.setTransform(dpr, 0, 0, dpr, 0, 0);
    const W = c.clientWidth, H = c.clientHeight;
    const L = 44, R = 8, T = 6, B = 20;
    g.clearRect(0, 0, W, H);
    const s = this.samples;
    const tEnd = s.length ? s[s.length - 1].t : 0;
    const tStart = tEnd - this.windowS;
    let fMax = 0.01;
    for (const p of s) fMax = Math.max(fMax, p.m);
    fMax = niceCeil(fMax);
    const x = (t) => L + ((t - tStart) / this.windowS) * (W - L - R);
    const y = (f) => T + (1 - (f + fMax) / (2 * fMax)) * (H - T - B);
    // axes and grid
    g.strokeStyle = '#2a323d';
    g.fillStyle = '#8a94a3';
    g.font = '11px system-ui, sans-serif';
    g.lineWidth = 1;
    for (const f of [-fMax, -fMax / 2, 0, fMax / 2, fMax]) {
      g.beginPath(); g.moveTo(L, y(f)); g.lineTo(W - R, y(f)); g.stroke();
      g.fillText(`${+f.toPrecision(2)} N`, 2, y(f) + 4);
    }
    for (let k = 0; k <= this.windowS; k += 2) {
      const t = tEnd - k;
      g.fillText(k === 0 ? 'now' : `-${k} s`, x(t) - 12, H - 5);
    }
    const series = [(p) => p.f[0], (p) => p.f[1], (p) => p.f[2], (p) => p.m];
    series.forEach((get, i) => {
      g.strokeStyle = this.colors[i];
      g.lineWidth = i === 3 ? 2 : 1.2;
      g.beginPath();
      s.forEach((p, j) => (j ? g.lineTo(x(p.t), y(get(p))) : g.moveTo(x(p.t), y(get(p)))));
      g.stroke();
    });
  }
}

function niceCeil(v) {
  const e = Math.pow(10, Math.floor(Math.log10(v)));
  for (const m of [1, 2, 2.5, 5, 10]) if (v <= m * e) return m * e;
  return 10 * e;
}
