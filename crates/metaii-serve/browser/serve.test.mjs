// The browser test of `metaii serve`: headless Debian Chromium driven by playwright-core.
//
//   node serve.test.mjs            the page test, then the load test (METAII_LOAD_SECONDS of mixed requests)
//   node serve.test.mjs --bench    the page's latency per control (performance.now()), printed and written
//
// Environment: METAII_BIN (the metaii binary; default target/release/metaii), METAII_SERVE_TEST_OUT (screenshots
// and figures; default target/serve-test), CHROMIUM (default /usr/bin/chromium), METAII_LOAD_SECONDS (120).
import { chromium } from 'playwright-core';
import { spawn } from 'node:child_process';
import { mkdirSync, mkdtempSync, writeFileSync, readFileSync, existsSync } from 'node:fs';
import { tmpdir, cpus } from 'node:os';
import { join, resolve, dirname } from 'node:path';
import { fileURLToPath } from 'node:url';
import assert from 'node:assert/strict';

const here = dirname(fileURLToPath(import.meta.url));
const repo = resolve(here, '../../..');
const bin = process.env.METAII_BIN || join(repo, 'target/release/metaii');
const out = process.env.METAII_SERVE_TEST_OUT || join(repo, 'target/serve-test');
const browserPath = process.env.CHROMIUM || '/usr/bin/chromium';
const bench = process.argv.includes('--bench');
mkdirSync(out, { recursive: true });

function log(...a) { console.log('serve-test:', ...a); }

/** Start `metaii serve --port 0 ARGS`; resolves with its base URL and the child. */
function startServer(args = []) {
  return new Promise((ok, fail) => {
    const child = spawn(bin, ['serve', '--port', '0', ...args], { stdio: ['ignore', 'pipe', 'pipe'] });
    let text = '';
    const timer = setTimeout(() => fail(new Error(`metaii serve did not start: ${text}`)), 20000);
    child.stdout.on('data', (d) => {
      text += d;
      const m = /listening on (http:\/\/[^\s]+)\//.exec(text);
      if (m) { clearTimeout(timer); ok({ url: m[1], child }); }
    });
    child.stderr.on('data', (d) => { text += d; process.stderr.write(`[server] ${d}`); });
    child.on('exit', (code) => { clearTimeout(timer); fail(new Error(`metaii serve exited with ${code}: ${text}`)); });
  });
}

/** Linear luminance of the retinal canvas, and per glyph window its sharpness from the pixels
 * (sum |grad I|^2 / sum I^2 by central differences over the window's interior, over the ideal image's figure)
 * and its centroid in pixels. Runs in the page. */
function pixelFigures() {
  const c = document.getElementById('retina');
  const { width: w, height: h } = c;
  const px = c.getContext('2d').getImageData(0, 0, w, h).data;
  const lin = (v) => { v /= 255; return v <= 0.04045 ? v / 12.92 : ((v + 0.055) / 1.055) ** 2.4; };
  const I = new Float64Array(w * h);
  for (let i = 0; i < w * h; i++) I[i] = lin(px[4 * i]) + lin(px[4 * i + 1]) + lin(px[4 * i + 2]);
  const out = {};
  for (const g of window.metaii.lastView.glyphs) {
    const [r0, r1, c0, c1] = g.window_px;
    let grad = 0, e = 0, s = 0, sx = 0, sy = 0;
    for (let r = Math.max(r0, 1); r < Math.min(r1, h - 1); r++) {
      for (let k = Math.max(c0, 1); k < Math.min(c1, w - 1); k++) {
        const gx = (I[r * w + k + 1] - I[r * w + k - 1]) / 2, gy = (I[(r + 1) * w + k] - I[(r - 1) * w + k]) / 2;
        grad += gx * gx + gy * gy; e += I[r * w + k] ** 2;
        s += I[r * w + k]; sx += k * I[r * w + k]; sy += r * I[r * w + k];
      }
    }
    out[g.name] = { sharpness: e > 0 ? grad / e / g.ideal_gradient_energy_px : 0, cx: sx / s, cy: sy / s };
  }
  return out;
}

/** Wait until the page has drawn and described the current state, its EIA and its focus figures. */
async function settled(page, timeout = 60000) {
  try {
    await page.waitForFunction(() => {
      const m = window.metaii, q = new URLSearchParams(location.search);
      const key = q.toString();
      return m.drawn === key && m.infoFor === key && m.focusFor === key && m.eiaDrawn === key && !document.querySelector('.err');
    }, null, { timeout, polling: 50 });
  } catch (e) {
    const state = await page.evaluate(() => {
      const m = window.metaii;
      return { key: location.search, drawn: m.drawn, infoFor: m.infoFor, focusFor: m.focusFor, eiaDrawn: m.eiaDrawn, errors: m.errors };
    });
    throw new Error(`the page did not settle: ${JSON.stringify(state)}`);
  }
}

async function setControl(page, id, value) {
  await page.fill(`#${id}`, String(value));
  await page.dispatchEvent(`#${id}`, 'change');
  await settled(page);
}

async function launch() {
  if (!existsSync(browserPath)) throw new Error(`${browserPath} not found: install Debian's chromium package (scripts/test.sh does)`);
  const profile = mkdtempSync(join(tmpdir(), 'metaii-chromium-'));
  return chromium.launchPersistentContext(profile, {
    executablePath: browserPath,
    headless: true,
    viewport: { width: 1500, height: 950 },
    args: ['--headless', '--no-sandbox', '--disable-gpu', '--disable-quic', '--no-first-run', '--disable-background-networking',
      '--disable-component-update', '--disable-sync'],
  });
}

async function pageTest(url) {
  const ctx = await launch();
  const page = ctx.pages()[0] || (await ctx.newPage());
  const errors = [];
  page.on('pageerror', (e) => errors.push(String(e)));
  try {
    // 1. Load the page and wait for both images.
    await page.goto(`${url}/?focus_mm=-36.25`);
    await settled(page);
    await page.screenshot({ path: join(out, '1-on-three.png') });
    // The glyphs overlap on the retina: each is measured shown alone (the page's "show layer" control).
    const each = async (tag) => {
      const f = {};
      for (const g of ['three', 'd']) {
        await page.selectOption('#solo', g);
        await settled(page);
        f[g] = (await page.evaluate(pixelFigures))[g];
        await page.screenshot({ path: join(out, `${tag}-${g}-alone.png`) });
      }
      await page.selectOption('#solo', '');
      await settled(page);
      return f;
    };
    const on3 = await each('1');
    log('accommodated on "3" (-36.25 mm):', JSON.stringify(on3));
    assert.ok(on3.three.sharpness > on3.d.sharpness, `on the "3" plane the "3" is the sharper glyph: ${JSON.stringify(on3)}`);
    // 2-3. Accommodate on the "D" plane: the sharper glyph changes.
    await setControl(page, 'focus_mm', -46.25);
    await page.screenshot({ path: join(out, '2-on-d.png') });
    const onD = await each('2');
    log('accommodated on "D" (-46.25 mm):', JSON.stringify(onD));
    assert.ok(onD.d.sharpness > onD.three.sharpness, `on the "D" plane the "D" is the sharper glyph: ${JSON.stringify(onD)}`);
    const focus = await page.evaluate(() => window.metaii.lastFocus);
    assert.equal(focus.sharper, 'd', 'the page\'s focus-cue figures agree');
    assert.ok(Math.abs(parseFloat(await page.inputValue('#vergence')) - 1 / (0.02 + 0.04625)) < 1e-3, 'the dioptre control follows');
    // 4. Move the view angle: the glyphs' relative position changes (motion parallax). Through a pupil smaller
    // than the eye's travel (1 mm against 0.7 mm for 2 deg at the 20 mm relief): with the 4 mm pupil the
    // integral image shows little parallax (metaii focus-cue: -0.23 mrad against the pinhole's -1.87).
    await setControl(page, 'pupil_mm', 1);
    const still = await each('3');
    await setControl(page, 'angle_deg', 2);
    await page.screenshot({ path: join(out, '4-on-d-2deg-pupil-1mm.png') });
    const moved = await each('4');
    const rel = (f) => f.three.cx - f.d.cx;
    const shift = rel(moved) - rel(still);
    log(`relative x of "3" against "D", 1 mm pupil: ${rel(still).toFixed(2)} px at 0 deg, ${rel(moved).toFixed(2)} px at 2 deg`);
    // The pinhole prediction is -1.87 mrad, -7.4 retinal samples of 0.25 mrad: the near glyph moves against the eye.
    assert.ok(shift < -3, `the near glyph moves against the far one by more than 3 samples: ${shift.toFixed(2)}`);
    // The permalink reproduces the state.
    const link = await page.getAttribute('#permalink', 'href');
    assert.ok(link.includes('focus_mm=-46.25') && link.includes('angle_deg=2'), link);
    // The reference for the current view, with its error.
    await page.click('#reference');
    await page.waitForFunction(() => window.metaii.lastReference && document.getElementById('ref_canvas'), null, { timeout: 90000 });
    const ref = await page.evaluate(() => window.metaii.lastReference);
    log(`reference: rel. L2 of the fast image ${(100 * ref.rel_l2_fast_vs_reference).toFixed(1)} %`);
    assert.ok(ref.rel_l2_fast_vs_reference > 0 && ref.rel_l2_fast_vs_reference < 0.5);
    await page.waitForTimeout(300);
    await page.screenshot({ path: join(out, '5-reference.png') });
    // A bad value shows the server's one-line message and the page keeps working.
    await page.fill('#pupil_mm', '-1');
    await page.dispatchEvent('#pupil_mm', 'change');
    await page.waitForSelector('.err', { timeout: 20000 });
    const msg = await page.textContent('.err');
    assert.ok(msg.includes('pupil_mm'), msg);
    await page.screenshot({ path: join(out, '6-bad-pupil.png') });
    await setControl(page, 'pupil_mm', 3);
    assert.deepEqual(errors, [], 'no page errors');
    log('page test passed; screenshots in', out);
  } finally {
    await ctx.close();
  }
}

/** The latency of each control from the change to the drawn image, performance.now() in the page. */
async function latency(url) {
  const ctx = await launch();
  const page = ctx.pages()[0] || (await ctx.newPage());
  const steps = {
    'accommodation (new eye)': ['focus_mm', [-38, -40, -42, -44, -46]],
    'view angle (new eye)': ['angle_deg', [0.5, 1, 1.5, 2, 2.5]],
    'pupil (new eye)': ['pupil_mm', [3.5, 3, 2.5, 2, 4]],
    'eye relief (new eye)': ['relief_mm', [19, 18, 21, 22, 20]],
    'gap (new table and eye)': ['gap_mm', [4.95, 4.9, 5.05, 5.1, 5]],
    'layer depth (new table, prepared eye)': ['depth_1', [-47, -48, -49, -50, -46.25]],
    'colour (prepared eye)': ['colour', ['green', 'red', 'blue', 'white', 'green']],
    'revisit (cached image)': ['focus_mm', [-38, -40, -42, -44, -46]],
    'lens model (new kernel)': ['lens', ['quantized', 'ideal', 'quantized', 'ideal', 'pillars']],
  };
  const rows = [];
  try {
    await page.goto(`${url}/?focus_mm=-36.25`);
    await settled(page);
    for (const [name, [id, values]] of Object.entries(steps)) {
      if (name.startsWith('revisit')) {
        // Back to the accommodation step's state: its images are cached.
        await page.selectOption('#colour', 'white');
        await settled(page);
        await setControl(page, 'angle_deg', 0);
      }
      const ms = [], server = [], parts = [];
      for (const v of values) {
        const before = await page.evaluate(() => window.metaii.timings.length);
        if (id === 'lens' || id === 'colour') {
          await page.selectOption(`#${id}`, String(v));
          await settled(page, 180000);
        } else {
          await setControl(page, id, v);
        }
        const t = await page.evaluate((n) => window.metaii.timings.slice(n), before);
        if (!t.length) throw new Error(`${name}: no image was drawn after setting ${id} to ${v}`);
        ms.push(t[t.length - 1].ms);
        server.push(t[t.length - 1].server_ms);
        parts.push(t[t.length - 1]);
      }
      const sorted = [...ms].sort((a, b) => a - b);
      rows.push({ control: name, median_ms: sorted[Math.floor(sorted.length / 2)], min_ms: sorted[0], max_ms: sorted[sorted.length - 1], runs: ms, server_ms: server, parts });
      if (name.startsWith('lens')) await page.selectOption('#lens', 'ideal');
      if (name.startsWith('lens')) await settled(page);
    }
    await page.screenshot({ path: join(out, 'latency-last.png') });
  } finally {
    await ctx.close();
  }
  const cpu = (cpus()[0] || {}).model || 'unknown';
  const report = { cpu, cores: cpus().length, retina: 512, rows };
  writeFileSync(join(out, 'latency.json'), JSON.stringify(report, null, 1));
  console.log(`CPU: ${cpu} (${cpus().length} cores); 512 x 512 retinal image, change to drawn, performance.now()`);
  for (const r of rows) {
    console.log(`${r.control.padEnd(40)} median ${r.median_ms.toFixed(0).padStart(5)} ms  (min ${r.min_ms.toFixed(0)}, max ${r.max_ms.toFixed(0)})  runs ${r.runs.map((x) => x.toFixed(0)).join(', ')}; server ${r.server_ms.map((x) => x.toFixed(0)).join(', ')}`);
  }
}

/** The server's resident memory and cache, from /api/stats. */
async function stats(url) { return (await fetch(`${url}/api/stats`)).json(); }

/** 200 concurrent view requests, then METAII_LOAD_SECONDS of mixed requests from 8 clients. Nothing but the
 * deliberate 400s fails, the cache stays within its limit, the process's memory within limit + 400 MB, and the
 * server answers afterwards. */
async function loadTest() {
  const cacheMiB = 256;
  const { url, child } = await startServer(['--cache', `${cacheMiB}MiB`]);
  const seconds = parseFloat(process.env.METAII_LOAD_SECONDS || '120');
  const counts = {};
  const bad = [];
  const hit = async (path, expect) => {
    const r = await fetch(`${url}${path}`);
    await r.arrayBuffer();
    counts[r.status] = (counts[r.status] || 0) + 1;
    if (r.status !== expect) bad.push(`${path}: ${r.status}, expected ${expect}`);
  };
  try {
    const t0 = performance.now();
    const burst = [];
    for (let i = 0; i < 200; i++) burst.push(hit(`/api/view?retina=256&angle_deg=${(i % 10) * 0.5}&focus_mm=-${36 + (i % 4)}`, 200));
    await Promise.all(burst);
    log(`200 concurrent views in ${((performance.now() - t0) / 1e3).toFixed(1)} s`);
    let maxRss = 0, maxCache = 0;
    const end = performance.now() + seconds * 1e3;
    let n = 0;
    const mix = [
      () => hit(`/api/view?retina=256&angle_deg=${(Math.random() * 6 - 3).toFixed(1)}&focus_mm=-${(36 + Math.random() * 12).toFixed(1)}`, 200),
      () => hit(`/api/view?format=json&retina=256&colour=green&pupil_mm=${(2 + Math.random() * 2).toFixed(1)}`, 200),
      () => hit(`/api/render?depth_mm=-${(30 + Math.random() * 10).toFixed(1)},-50`, 200),
      () => hit('/api/system', 200),
      () => hit(`/api/focus-cue?retina=256&focus_mm=-${(36 + Math.random() * 12).toFixed(1)}`, 200),
      () => hit('/api/view?focus_mm=oops', 400),
      () => hit('/api/system?scene=..%2F..%2Fetc%2Fpasswd', 400),
    ];
    const worker = async () => {
      while (performance.now() < end) { await mix[Math.floor(Math.random() * mix.length)](); n++; }
    };
    const watcher = (async () => {
      while (performance.now() < end) {
        const s = await stats(url);
        maxRss = Math.max(maxRss, s.rss_bytes || 0); maxCache = Math.max(maxCache, s.cache.bytes);
        await new Promise((r) => setTimeout(r, 500));
      }
    })();
    await Promise.all([...Array(8)].map(worker).concat([watcher]));
    const s = await stats(url);
    log(`${n} mixed requests in ${seconds} s: statuses ${JSON.stringify(counts)}; cache ${(maxCache / 2 ** 20).toFixed(0)} MiB at most of ${cacheMiB}; RSS ${(maxRss / 2 ** 20).toFixed(0)} MiB at most`);
    assert.deepEqual(bad, [], 'no error but the deliberate 400s');
    assert.ok(maxCache <= cacheMiB * 2 ** 20, 'the cache stays within its limit');
    assert.ok(maxRss < (cacheMiB + 400) * 2 ** 20, `memory stays bounded: ${maxRss} bytes`);
    const r = await fetch(`${url}/api/view?retina=64&format=json`);
    assert.equal(r.status, 200, 'the server answers afterwards');
    writeFileSync(join(out, 'load.json'), JSON.stringify({ burst: 200, mixed: n, seconds, statuses: counts, max_rss_bytes: maxRss, max_cache_bytes: maxCache, cache_limit_bytes: cacheMiB * 2 ** 20, final: s }, null, 1));
    log('load test passed');
  } finally {
    child.kill('SIGTERM');
  }
}

const { url, child } = await startServer();
try {
  if (bench) {
    await latency(url);
  } else {
    await pageTest(url);
  }
} finally {
  child.kill('SIGTERM');
}
if (!bench) await loadTest();
process.exit(0);
