// metaii serve's page: controls -> URL query -> /api/* -> images and figures. No dependencies.
'use strict';
const $ = (id) => document.getElementById(id);
const client = Math.random().toString(36).slice(2, 10);
let seq = 0;
let sys = null; // the /api/system answer
const metaii = (window.metaii = { timings: [], lastView: null, lastFocus: null, drawn: null, eiaDrawn: null, focusFor: null, infoFor: null, errors: [] });
const inflight = {};

const SYSTEM_KEYS = ['system', 'scene', 'pupil_mm', 'relief_mm', 'gap_mm', 'depth_mm'];

function num(id) { const v = parseFloat($(id).value); return Number.isFinite(v) ? v : null; }
function fmt(v, d = 3) { return v === null || v === undefined || !Number.isFinite(v) ? '-' : Number(v).toFixed(d); }

/** The state as query pairs, in the order of KEYS. */
function stateQuery() {
  const q = new URLSearchParams();
  if ($('system').value) q.set('system', $('system').value);
  if ($('scene').value) q.set('scene', $('scene').value);
  const f = $('focus_mm').value.trim();
  q.set('focus_mm', f === '' || f === 'inf' ? 'inf' : f);
  q.set('angle_deg', $('angle_deg').value || '0');
  for (const k of ['pupil_mm', 'relief_mm', 'gap_mm']) if ($(k).value !== '') q.set(k, $(k).value);
  q.set('lens', $('lens').value);
  q.set('levels', $('levels').value || '8');
  q.set('colour', $('colour').value);
  const depths = [...document.querySelectorAll('.depth')].map((e) => e.value);
  if (depths.length) q.set('depth_mm', depths.join(','));
  if ($('solo') && $('solo').value) q.set('solo', $('solo').value);
  return q;
}

function pupilZ() { const d = (num('relief_mm') ?? sys.eye_relief_m * 1e3) * 1e-3; return d * Math.cos((num('angle_deg') ?? 0) * Math.PI / 180); }
function vergenceOf(zMm) { return Number.isFinite(zMm) ? 1 / (pupilZ() - zMm * 1e-3) : 0; }
function zOf(v) { return v > 0 ? (pupilZ() - 1 / v) * 1e3 : Infinity; }

function setAccommodation(from) {
  if (from === 'focus_mm') {
    const t = $('focus_mm').value.trim();
    const z = t === 'inf' || t === '' ? Infinity : parseFloat(t);
    const v = vergenceOf(z);
    $('vergence').value = v.toFixed(3); $('vergence_range').value = v;
  } else {
    const v = from === 'vergence_range' ? parseFloat($('vergence_range').value) : parseFloat($('vergence').value);
    if (!Number.isFinite(v) || v < 0) return;
    $('vergence').value = v.toFixed(3); $('vergence_range').value = v;
    const z = zOf(v);
    $('focus_mm').value = Number.isFinite(z) ? z.toFixed(3) : 'inf';
  }
}

/** Fetch `path` for the current state, superseding this channel's previous request. */
async function latest(channel, path, extra, handle) {
  if (inflight[channel]) inflight[channel].abort();
  const ac = new AbortController();
  inflight[channel] = ac;
  const q = stateQuery();
  for (const [k, v] of Object.entries(extra || {})) q.set(k, v);
  // One client id per channel: a reference never supersedes the live image, nor the image the reference.
  q.set('client', `${client}.${channel}`); q.set('seq', String(++seq));
  try {
    const r = await fetch(`${path}?${q}`, { signal: ac.signal });
    if (r.status === 409) return; // superseded: a newer request is on its way
    if (!r.ok) {
      const e = await r.json().catch(() => ({ error: `${r.status} ${r.statusText}` }));
      showError(`${path}: ${e.error}`);
      return;
    }
    await handle(r);
  } catch (e) {
    if (e.name !== 'AbortError') showError(`${path}: ${e.message}`);
  } finally {
    if (inflight[channel] === ac) delete inflight[channel];
  }
}

function showError(msg) {
  metaii.errors.push(msg);
  $('status').innerHTML = `<div class="err"></div>`;
  $('status').firstChild.textContent = msg;
}

async function draw(canvas, r) {
  const bmp = await createImageBitmap(await r.blob());
  if (canvas.width !== bmp.width || canvas.height !== bmp.height) { canvas.width = bmp.width; canvas.height = bmp.height; }
  canvas.getContext('2d').drawImage(bmp, 0, 0);
  await new Promise(requestAnimationFrame);
}

function serverMs(r) { const m = /dur=([0-9.]+)/.exec(r.headers.get('server-timing') || ''); return m ? parseFloat(m[1]) : null; }

function ticks(el, half, unit, digits) {
  el.innerHTML = '';
  for (const f of [-1, -0.5, 0, 0.5, 1]) { const s = document.createElement('span'); s.textContent = (f * half).toFixed(digits); el.appendChild(s); }
  el.title = unit;
}

function requestView(control, t0) {
  const key = stateQuery().toString();
  const sent = performance.now();
  latest('view', '/api/view', {}, async (r) => {
    const answered = performance.now();
    await draw($('retina'), r);
    const ms = performance.now() - t0;
    metaii.drawn = key;
    metaii.timings.push({ control, ms, server_ms: serverMs(r), before_send_ms: sent - t0, answer_ms: answered - sent, draw_ms: performance.now() - answered });
    $('latency').textContent = `${control}: ${ms.toFixed(0)} ms`;
    // The focus-cue figures after the image: their through-focus curve must not slow the image down.
    requestFocus();
  });
  latest('view.json', '/api/view', { format: 'json' }, async (r) => {
    const v = await r.json();
    metaii.lastView = v; metaii.infoFor = key;
    showView(v);
  });
}

function requestFocus() {
  const key = stateQuery().toString();
  latest('focus', '/api/focus-cue', {}, async (r) => {
    const f = await r.json();
    metaii.lastFocus = f; metaii.focusFor = key;
    showFocus(f);
  });
}

function requestEia() {
  const key = stateQuery().toString();
  latest('eia', '/api/render', {}, async (r) => { await draw($('eia'), r); metaii.eiaDrawn = key; });
}

async function requestSystem() {
  const q = new URLSearchParams();
  const cur = stateQuery();
  for (const k of SYSTEM_KEYS) if (cur.has(k)) q.set(k, cur.get(k));
  const r = await fetch(`/api/system?${q}`);
  const s = await r.json();
  if (!r.ok) { showError(`/api/system: ${s.error}`); return false; }
  sys = s;
  const p = sys.system.pixel_pitch_m * sys.system.resolution[0] * 1e3 / 2;
  ticks($('eia_ticks'), p, 'mm', 2);
  return true;
}

function showView(v) {
  const half = v.retina.samples * v.retina.pitch_rad / 2 * 180 / Math.PI;
  ticks($('retina_ticks'), half, 'deg', 1);
  $('view_caption').textContent = `(${v.method}, ${fmt(v.vergence_per_m, 2)} D, view ${fmt(v.view_angle_rad * 180 / Math.PI, 1)} deg, pupil ${fmt(v.pupil_diameter_m * 1e3, 2)} mm${v.eye_cached ? ', prepared eye' : ''})`;
  const w = $('warnings'); w.innerHTML = '';
  if (!v.warnings.length) { w.innerHTML = '<div class="ok">No warnings: the fast method is inside its tested region here.</div>'; }
  for (const t of v.warnings) { const d = document.createElement('div'); d.className = 'warn'; d.textContent = t; w.appendChild(d); }
  const rows = [
    ['clipped energy (%)', (d) => fmt(100 * d.clipped_energy_fraction, 1)],
    ['clipped centroid error (mrad)', (d) => fmt(1e3 * d.clipped_centroid_error_rad, 3)],
    ['energy > 0.1 rad off axis (%)', (d) => fmt(100 * d.off_axis_energy_fraction, 1)],
    ['largest field angle (deg)', (d) => fmt(d.max_field_angle_rad * 180 / Math.PI, 2)],
    ['beam blur (mrad)', (d) => fmt(1e3 * d.beam_blur_rad, 3)],
    ['kernel window fraction', (d) => fmt(d.psf_window_fraction, 4)],
    ['lenses contributing', (d) => String(d.lenses)],
    ['crosstalk energy (%)', (d) => fmt(100 * d.crosstalk_energy_fraction, 1)],
  ];
  const t = $('diag');
  t.innerHTML = '<tr><th></th><th>R</th><th>G</th><th>B</th></tr>';
  for (const [name, f] of rows) {
    const tr = document.createElement('tr');
    tr.innerHTML = `<th>${name}</th>` + v.diagnostics.map((d) => `<td>${d.lenses ? f(d) : '-'}</td>`).join('');
    t.appendChild(tr);
  }
  const tr = document.createElement('tr');
  tr.innerHTML = `<th>image formation (ms)</th><td colspan="3">${fmt(1e3 * v.image_s, 1)} (eye prepared in ${fmt(1e3 * v.prepare_s, 1)})</td>`;
  t.appendChild(tr);
}

function showFocus(f) {
  const t = $('glyphs');
  t.innerHTML = '<tr><th>glyph</th><th>z (mm)</th><th>D</th><th>sharpness</th></tr>';
  for (const g of f.glyphs) {
    const tr = document.createElement('tr');
    for (const [tag, text] of [['th', g.name], ['td', fmt(g.z_m * 1e3, 2)], ['td', fmt(g.vergence_per_m, 2)], ['td', fmt(g.sharpness, 3)]]) {
      const c = document.createElement(tag); c.textContent = text; tr.appendChild(c);
    }
    t.appendChild(tr);
  }
  $('ratio').textContent = f.ratio ? `sharper: ${f.sharper}; focus-cue ratio ${fmt(f.ratio, 2)}` : `sharper: ${f.sharper}`;
  $('curve_def').textContent = f.definition;
  drawCurve(f);
}

function drawCurve(f) {
  const c = $('curve'), g = c.getContext('2d');
  const [W, H, L, R, T, B] = [c.width, c.height, 58, 22, 10, 34];
  g.clearRect(0, 0, W, H);
  const xs = f.curve.vergence_per_m;
  const ymax = Math.max(0.05, ...f.curve.sharpness.flat()) * 1.1;
  const X = (v) => L + (v - xs[0]) / (xs[xs.length - 1] - xs[0]) * (W - L - R);
  const Y = (s) => H - B - s / ymax * (H - T - B);
  g.strokeStyle = '#888'; g.fillStyle = '#333'; g.font = '11px sans-serif';
  g.strokeRect(L, T, W - L - R, H - T - B);
  for (let i = 0; i <= 4; i++) {
    const v = xs[0] + (xs[xs.length - 1] - xs[0]) * i / 4;
    g.fillText(v.toFixed(1), X(v) - 8, H - B + 13);
    const s = ymax * i / 4;
    g.fillText(s.toFixed(2), 24, Y(s) + 4);
  }
  g.fillText('accommodation (D from the pupil)', L + 40, H - 4);
  g.save(); g.translate(12, H / 2 + 50); g.rotate(-Math.PI / 2); g.fillText('sharpness (ideal = 1)', 0, 0); g.restore();
  const colours = ['#1f6fd0', '#d0501f', '#2a9a3a', '#8a3ad0'];
  f.curve.sharpness.forEach((ys, k) => {
    g.strokeStyle = colours[k % 4]; g.lineWidth = 1.6; g.beginPath();
    ys.forEach((y, i) => (i ? g.lineTo(X(xs[i]), Y(y)) : g.moveTo(X(xs[i]), Y(y))));
    g.stroke();
    g.setLineDash([3, 3]); g.beginPath(); const gv = f.glyphs[k].vergence_per_m; g.moveTo(X(gv), T); g.lineTo(X(gv), H - B); g.stroke(); g.setLineDash([]);
    g.fillStyle = colours[k % 4]; g.fillText(`${f.glyphs[k].name} (its plane dashed)`, L + 6, T + 14 + 13 * k);
  });
  g.strokeStyle = '#000'; g.lineWidth = 2; g.beginPath(); g.moveTo(X(f.vergence_per_m), T); g.lineTo(X(f.vergence_per_m), H - B); g.stroke();
  g.fillStyle = '#000'; g.fillText('now', X(f.vergence_per_m) + 3, H - B - 6);
  f.glyphs.forEach((gl, k) => { g.fillStyle = colours[k % 4]; g.beginPath(); g.arc(X(f.vergence_per_m), Y(gl.sharpness), 3.5, 0, 7); g.fill(); });
}

function buildDepths() {
  const box = $('depths'); box.innerHTML = '';
  const given = new URLSearchParams(location.search).get('depth_mm');
  const vals = given ? given.split(',') : null;
  sys.layers.forEach((l, i) => {
    const lab = document.createElement('label');
    lab.textContent = `layer "${l.name}" z (mm)`;
    const inp = document.createElement('input');
    inp.type = 'number'; inp.step = '0.25'; inp.className = 'depth'; inp.id = `depth_${i}`;
    inp.value = vals && vals[i] !== undefined ? vals[i] : (l.z_m * 1e3).toFixed(2);
    inp.addEventListener('change', (e) => changed(e.target.id));
    lab.appendChild(inp); box.appendChild(lab);
  });
  const lab = document.createElement('label');
  lab.textContent = 'show layer';
  const sel = document.createElement('select');
  sel.id = 'solo';
  sel.appendChild(new Option('all', ''));
  for (const l of sys.layers) sel.appendChild(new Option(l.name, l.name));
  const given_solo = new URLSearchParams(location.search).get('solo');
  if (given_solo) sel.value = given_solo;
  sel.addEventListener('change', () => changed('solo'));
  lab.appendChild(sel); box.appendChild(lab);
}

function updateUrl() {
  const q = stateQuery();
  history.replaceState(null, '', `?${q}`);
  $('permalink').href = `?${q}`;
}

async function changed(control) {
  const t0 = performance.now();
  if (['vergence', 'vergence_range', 'focus_mm'].includes(control)) setAccommodation(control);
  if (control === 'angle_range') $('angle_deg').value = $('angle_range').value;
  if (control === 'angle_deg') $('angle_range').value = $('angle_deg').value;
  if (['angle_deg', 'angle_range', 'relief_mm'].includes(control)) setAccommodation('focus_mm');
  // The URL first, synchronously: the page is not settled until the new state's answers are drawn.
  updateUrl();
  if (control === 'system' || control === 'scene') {
    for (const e of document.querySelectorAll('.depth')) e.remove();
    for (const k of ['pupil_mm', 'relief_mm', 'gap_mm']) $(k).value = '';
    history.replaceState(null, '', `?${stateQuery()}`);
    if (!(await requestSystem())) return;
    fillFromSystem(true);
    updateUrl();
  } else if (SYSTEM_KEYS.includes(control) || control.startsWith('depth_')) {
    requestSystem(); // beside the image, not before it: the controls already hold the new values
  }
  $('status').textContent = '';
  requestView(control, t0);
  requestEia();
}

function fillFromSystem(fresh) {
  const q = new URLSearchParams(location.search);
  const pick = (k, dflt) => (!fresh && q.has(k) ? q.get(k) : dflt);
  $('pupil_mm').value = pick('pupil_mm', (sys.pupil_diameter_m * 1e3).toFixed(2));
  $('relief_mm').value = pick('relief_mm', (sys.eye_relief_m * 1e3).toFixed(2));
  $('gap_mm').value = pick('gap_mm', (sys.gap_m * 1e3).toFixed(3));
  buildDepths();
  const near = sys.layers.length ? (sys.layers[0].z_m * 1e3).toFixed(2) : 'inf';
  $('focus_mm').value = pick('focus_mm', fresh ? near : (sys.system.cdp_z_m !== null ? near : 'inf'));
  setAccommodation('focus_mm');
}

async function start() {
  const q = new URLSearchParams(location.search);
  for (const k of ['lens', 'levels', 'colour', 'angle_deg', 'rays']) if (q.has(k)) $(k).value = q.get(k);
  $('angle_range').value = $('angle_deg').value || 0;
  if (!$('angle_deg').value) $('angle_deg').value = '0';
  const r0 = await fetch(`/api/system?${q.has('system') ? `system=${encodeURIComponent(q.get('system'))}` : ''}`);
  const first = await r0.json();
  if (!r0.ok) { showError(first.error); return; }
  // Names from the scene folder are text, never markup.
  for (const [id, names] of [['system', first.systems], ['scene', first.scenes]]) {
    $(id).appendChild(new Option('(served)', ''));
    for (const n of names) $(id).appendChild(new Option(n, n));
  }
  if (q.has('system')) $('system').value = q.get('system');
  if (q.has('scene')) $('scene').value = q.get('scene');
  if (!(await requestSystem())) return;
  fillFromSystem(false);
  for (const id of ['vergence', 'vergence_range', 'focus_mm', 'angle_deg', 'angle_range', 'pupil_mm', 'relief_mm', 'gap_mm', 'lens', 'levels', 'colour', 'system', 'scene']) {
    const ev = $(id).type === 'range' ? 'input' : 'change';
    $(id).addEventListener(ev, () => changed(id));
  }
  $('reference').addEventListener('click', reference);
  changed('load');
}

async function reference() {
  const rays = $('rays').value || '100';
  const t0 = performance.now();
  $('ref_out').textContent = 'computing the ray-sampled reference...';
  const key = stateQuery().toString();
  await latest('reference', '/api/view', { method: 'reference', rays, format: 'json' }, async (r) => {
    const v = await r.json();
    metaii.lastReference = v; metaii.referenceFor = key;
    $('ref_out').innerHTML = '';
    const d = document.createElement('div');
    d.textContent = `reference (${v.rays} rays per sample) in ${((performance.now() - t0) / 1e3).toFixed(1)} s: the fast image differs by ${fmt(100 * v.rel_l2_fast_vs_reference, 1)} % (relative L2 of luminance)`;
    $('ref_out').appendChild(d);
    const c = document.createElement('canvas'); c.style.width = '240px'; c.style.height = '240px'; c.id = 'ref_canvas';
    $('ref_out').appendChild(c);
    await latest('reference.png', '/api/view', { method: 'reference', rays }, (p) => draw(c, p));
  });
}

start();
