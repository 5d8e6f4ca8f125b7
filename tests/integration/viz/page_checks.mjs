// What the browser tests read off the page (tensorhap-viz's viz/web): the 3D view's pixels and the DOM's force, and
// the headless Chromium flags they share. analyseCanvas and readPage run inside the page (page.evaluate).

// Root in CI needs --no-sandbox; the closed network refuses Chromium's background connections; WebGL on the CPU
// via SwiftShader (no GPU here).
export const chromiumArgs = ['--no-sandbox', '--disable-quic', '--no-first-run', '--disable-background-networking',
  '--disable-component-update', '--disable-sync', '--use-angle=swiftshader', '--enable-unsafe-swiftshader',
  '--ignore-gpu-blocklist'];

// The 3D view's pixels, read back from the WebGL canvas (preserveDrawingBuffer), classified in the page.
export const analyseCanvas = () => {
  const gl = document.querySelector('#view canvas');
  const c = document.createElement('canvas');
  c.width = gl.width; c.height = gl.height;
  const g = c.getContext('2d');
  g.drawImage(gl, 0, 0);
  const px = g.getImageData(0, 0, c.width, c.height).data;
  const bg = [13, 17, 23];  // renderer.setClearColor(0x0d1117)
  let organ = 0, warm = 0, cool = 0, background = 0;
  for (let i = 0; i < px.length; i += 4) {
    const r = px[i], gg = px[i + 1], b = px[i + 2];
    const dbg = Math.abs(r - bg[0]) + Math.abs(gg - bg[1]) + Math.abs(b - bg[2]);
    if (dbg < 12) { background++; continue; }
    const sat = Math.max(r, gg, b) - Math.min(r, gg, b);
    if (dbg > 60 && sat > 25) {  // the colour map is saturated; the grey tool and the dark background are not
      organ++;
      if (r > b + 40) warm++;
      else if (b > r + 20) cool++;
    }
  }
  const n = px.length / 4;
  return { width: c.width, height: c.height, organ: organ / n, warm: warm / n, cool: cool / n,
    background: background / n, colours: window.tensorhapViz.colours, png: c.toDataURL('image/png') };
};

export const readPage = () => {
  const v = window.tensorhapViz, t = (id) => document.getElementById(id).textContent;
  return { last: v.last, patches: v.patches, load: v.load, hello: v.hello, connected: v.connected,
    dom: { mag: t('force-mag'), x: t('force-x'), y: t('force-y'), z: t('force-z'), tick: t('tick') },
    fault: { hidden: document.getElementById('fault').hidden, text: t('fault') }, latency: v.latency };
};

