// The spmhd web page: vanilla JavaScript, no build step. Every request to /v1 goes
// through api(), which adds the token (if one is set) as Authorization: Bearer.
'use strict';

const $ = (id) => document.getElementById(id);
const FINAL = new Set(['succeeded', 'failed', 'cancelled']);
// Event streams held open for the jobs list (the server caps streams per caller).
const MAX_WATCHED = 8;
const TOKEN_KEY = 'spmhd-token';
const COLOURS = ['#1f77b4', '#ff7f0e', '#2ca02c', '#d62728', '#9467bd'];

let token = localStorage.getItem(TOKEN_KEY) || '';
let scenes = [];
const watched = new Map();
let jobView = null;

function el(tag, attrs, ...children) {
  const e = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs || {})) {
    if (k === 'class') e.className = v; else e.setAttribute(k, v);
  }
  for (const c of children) e.append(c);
  return e;
}

function showError(e) {
  $('error').textContent = e ? String(e.message || e) : '';
}

async function api(path, options) {
  const o = Object.assign({}, options || {});
  o.headers = Object.assign({}, o.headers || {});
  if (token) o.headers['Authorization'] = 'Bearer ' + token;
  const r = await fetch(path, o);
  if (!r.ok) {
    let message = r.status + ' ' + r.statusText;
    try {
      const b = await r.json();
      if (b.error) {
        message = r.status + ' ' + b.error.code + ': ' + b.error.message +
          (b.error.field ? ' (' + b.error.field + ')' : '');
      }
    } catch (_) { /* not JSON: the status says it */ }
    const err = new Error(message);
    err.status = r.status;
    err.retryAfter = Number(r.headers.get('Retry-After')) || 2;
    throw err;
  }
  return r;
}

async function json(path, options) {
  return (await api(path, options)).json();
}

// Server-sent events read from a fetch stream, so that the Authorization header goes
// with the request (an EventSource cannot send one). Calls onEvent(name, data).
async function follow(path, onEvent, signal) {
  const r = await api(path, { signal, headers: { Accept: 'text/event-stream' } });
  const reader = r.body.getReader();
  const decoder = new TextDecoder();
  let buffer = '';
  for (;;) {
    const { value, done } = await reader.read();
    if (done) return;
    buffer += decoder.decode(value, { stream: true }).replace(/\r\n?/g, '\n');
    let end;
    while ((end = buffer.indexOf('\n\n')) >= 0) {
      const block = buffer.slice(0, end);
      buffer = buffer.slice(end + 2);
      let name = 'message';
      const data = [];
      for (const line of block.split('\n')) {
        if (line === '' || line.startsWith(':')) continue;
        const i = line.indexOf(':');
        const field = i < 0 ? line : line.slice(0, i);
        let v = i < 0 ? '' : line.slice(i + 1);
        if (v.startsWith(' ')) v = v.slice(1);
        if (field === 'event') name = v;
        else if (field === 'data') data.push(v);
      }
      if (data.length) onEvent(name, JSON.parse(data.join('\n')));
    }
  }
}

function bar(fraction) {
  const inner = el('span');
  inner.style.width = Math.round(100 * Math.min(1, Math.max(0, fraction || 0))) + '%';
  return el('span', { class: 'bar' }, inner);
}

function statusText(status) {
  return el('span', { class: 'status status-' + status }, status);
}

// ---- the jobs list -------------------------------------------------------------

function jobRow(job) {
  const spec = job.spec || {};
  const tr = el('tr', { id: 'job-' + job.id, 'data-status': job.status });
  tr.append(
    el('td', {}, el('a', { href: '#job/' + job.id, class: 'job-link' }, job.id.slice(0, 8))),
    el('td', {}, (spec.scene || '') + (spec.dim ? ' ' + spec.dim + 'D' : '')),
    el('td', { class: 'status-cell' }, statusText(job.status)),
    el('td', { class: 'progress-cell' }, bar(job.progress && job.progress.fraction)),
    el('td', {}, job.created_at || ''),
  );
  return tr;
}

function updateRow(id, status, fraction) {
  const tr = $('job-' + id);
  if (!tr) return;
  if (status) {
    tr.dataset.status = status;
    tr.querySelector('.status-cell').replaceChildren(statusText(status));
    if (status === 'succeeded') fraction = 1;
  }
  if (fraction !== undefined) tr.querySelector('.progress-cell').replaceChildren(bar(fraction));
}

function watch(id) {
  if (watched.has(id) || watched.size >= MAX_WATCHED) return;
  const controller = new AbortController();
  watched.set(id, controller);
  follow('/v1/jobs/' + id + '/events', (name, d) => {
    if (name === 'status') updateRow(id, d.status);
    else if (name === 'progress') updateRow(id, undefined, d.fraction);
  }, controller.signal)
    .catch(() => { /* the stream ended or was stopped: the list shows the last state */ })
    .finally(() => watched.delete(id));
}

async function loadJobs() {
  const body = await json('/v1/jobs?limit=50');
  $('jobs').replaceChildren(...body.jobs.map(jobRow));
  for (const job of body.jobs) if (!FINAL.has(job.status)) watch(job.id);
}

// ---- the form ------------------------------------------------------------------

function sceneDefaults() {
  const scene = scenes.find((s) => s.name === $('scene').value);
  return scene ? scene.defaults[$('dim').value] || {} : {};
}

function fillDefaults() {
  const d = sceneDefaults();
  for (const key of ['resolution', 't_end', 'snapshot_interval']) {
    $(key).value = d[key] !== undefined ? d[key] : '';
  }
}

function chooseScene() {
  const scene = scenes.find((s) => s.name === $('scene').value);
  if (!scene) return;
  $('dim').replaceChildren(...scene.dims.map((d) => el('option', { value: String(d) }, d + 'D')));
  $('scene-description').textContent = scene.description + '. Reference: ' + scene.reference + '.';
  fillDefaults();
}

async function loadScenes() {
  scenes = (await json('/v1/scenes')).scenes;
  $('scene').replaceChildren(...scenes.map((s) => el('option', { value: s.name }, s.name)));
  chooseScene();
}

async function submitJob(event) {
  event.preventDefault();
  showError();
  const spec = { scene: $('scene').value, dim: Number($('dim').value) };
  for (const key of ['resolution', 't_end', 'snapshot_interval']) {
    if ($(key).value !== '') spec[key] = Number($(key).value);
  }
  try {
    await api('/v1/jobs', {
      method: 'POST',
      headers: { 'Content-Type': 'application/json' },
      body: JSON.stringify(spec),
    });
    await loadJobs();
  } catch (e) {
    showError(e);
  }
}

// ---- plots ---------------------------------------------------------------------

function niceLabel(v) {
  if (v === 0) return '0';
  const a = Math.abs(v);
  return a >= 1e-3 && a < 1e4 ? String(Number(v.toPrecision(4))) : v.toExponential(2);
}

// Lines of (x, y) points on a canvas, with labelled ranges and a legend; logY plots
// log10 of the positive values.
function plot(canvas, title, xLabel, series, logY) {
  const ctx = canvas.getContext('2d');
  const w = canvas.width, h = canvas.height, left = 70, right = 10, top = 24, bottom = 36;
  ctx.clearRect(0, 0, w, h);
  ctx.font = '12px sans-serif';
  ctx.fillStyle = '#222';
  ctx.fillText(title, left, 14);
  const ty = (y) => (logY ? (y > 0 ? Math.log10(y) : NaN) : y);
  const pts = series.map((s) => s.points.map(([x, y]) => [x, ty(y)]).filter((p) => isFinite(p[0]) && isFinite(p[1])));
  const all = pts.flat();
  if (all.length === 0) {
    ctx.fillText('no rows yet', left, h / 2);
    return;
  }
  let [x0, x1] = [Math.min(...all.map((p) => p[0])), Math.max(...all.map((p) => p[0]))];
  let [y0, y1] = [Math.min(...all.map((p) => p[1])), Math.max(...all.map((p) => p[1]))];
  if (x1 === x0) x1 = x0 + 1;
  if (y1 === y0) { const pad = Math.abs(y0) * 0.01 || 1; y0 -= pad; y1 += pad; }
  const sx = (x) => left + (x - x0) / (x1 - x0) * (w - left - right);
  const sy = (y) => top + (1 - (y - y0) / (y1 - y0)) * (h - top - bottom);
  ctx.strokeStyle = '#888';
  ctx.strokeRect(left, top, w - left - right, h - top - bottom);
  const yText = (y) => (logY ? '1e' + y.toFixed(2) : niceLabel(y));
  ctx.fillText(yText(y1), 2, top + 10);
  ctx.fillText(yText(y0), 2, h - bottom);
  ctx.fillText(niceLabel(x0), left, h - bottom + 14);
  ctx.fillText(niceLabel(x1), w - right - 40, h - bottom + 14);
  ctx.fillText(xLabel, (w - left) / 2 + left - 10, h - 6);
  pts.forEach((p, k) => {
    const colour = COLOURS[k % COLOURS.length];
    ctx.strokeStyle = colour;
    ctx.beginPath();
    p.forEach(([x, y], i) => (i ? ctx.lineTo(sx(x), sy(y)) : ctx.moveTo(sx(x), sy(y))));
    ctx.stroke();
    ctx.fillStyle = colour;
    ctx.fillText(series[k].label, w - right - 90, top + 14 + 14 * k);
  });
  ctx.fillStyle = '#222';
}

function plotDiagnostics(rows) {
  const line = (key) => rows.filter((r) => r[key] !== undefined && r[key] !== null).map((r) => [r.t, r[key]]);
  const energy = ['e_tot', 'e_kin', 'e_int', 'e_mag', 'e_pot']
    .map((key) => ({ label: key, points: line(key) }))
    .filter((s) => s.points.some((p) => p[1] !== 0));
  plot($('plot-energy'), 'energy', 't [s]', energy, false);
  const dt = [{ label: 'dt', points: line('dt') }];
  if (rows.some((r) => r.divb_max !== undefined)) dt.push({ label: 'divb_max', points: line('divb_max') });
  plot($('plot-dt'), 'dt (and h|div B|/|B|), log scale', 't [s]', dt, true);
}

// ---- the job page --------------------------------------------------------------

function showSummary(job) {
  const rows = [];
  const errors = (job.summary && job.summary.errors) || {};
  for (const [k, v] of Object.entries(errors)) rows.push(el('tr', {}, el('th', {}, k), el('td', {}, niceLabel(v))));
  if (job.error) rows.push(el('tr', {}, el('th', {}, 'error'), el('td', {}, job.error)));
  $('job-errors').replaceChildren(...rows);
}

function showState(status, progress) {
  if (status) $('job-status').replaceChildren(statusText(status));
  if (progress) {
    $('job-bar').style.width = Math.round(100 * progress.fraction) + '%';
    $('job-progress').textContent = 't = ' + niceLabel(progress.t) + ' of ' + niceLabel(progress.t_end) +
      ', step ' + progress.step + (progress.eta_s ? ', about ' + Math.round(progress.eta_s) + ' s left' : '');
  }
  if (status) $('job-cancel').hidden = FINAL.has(status);
}

async function download(href, name) {
  try {
    const blob = await (await api(href)).blob();
    const a = el('a', { href: URL.createObjectURL(blob), download: name });
    a.click();
    setTimeout(() => URL.revokeObjectURL(a.href), 10000);
  } catch (e) {
    showError(e);
  }
}

function renderQuery() {
  const q = new URLSearchParams({
    field: $('render-field').value,
    kind: $('render-kind').value,
    axis: $('render-axis').value,
    log: $('render-log').checked ? 'true' : 'false',
    pixels: $('render-pixels').value,
  });
  return q.toString();
}

// Fetches a picture (with the token) into img; waits and retries while the server is
// busy with other pictures.
async function loadRender(img, note, href) {
  for (let attempt = 0; attempt < 10; attempt++) {
    try {
      const blob = await (await api(href + '/render.png?' + renderQuery())).blob();
      if (img.src) URL.revokeObjectURL(img.src);
      img.src = URL.createObjectURL(blob);
      note.textContent = '';
      return;
    } catch (e) {
      if (e.status !== 429) { note.textContent = e.message; return; }
      await new Promise((done) => setTimeout(done, 1000 * e.retryAfter));
    }
  }
}

function snapshotBlock(view, snap) {
  const img = el('img', { class: 'render', alt: 'snapshot ' + snap.index, 'data-index': String(snap.index) });
  const note = el('span', { class: 'render-note' });
  const h5 = el('button', { type: 'button' }, 'HDF5');
  h5.onclick = () => download(snap.href, 'snapshot_' + String(snap.index).padStart(4, '0') + '.h5');
  const dump = el('button', { type: 'button' }, 'Phantom dump');
  dump.onclick = () => download(snap.href + '?format=phantom', 'snapshot_' + String(snap.index).padStart(5, '0'));
  const div = el('div', { class: 'snapshot' },
    'snapshot ' + snap.index + ', t = ' + niceLabel(snap.t) + ' s, ' + snap.bytes + ' bytes ', h5, ' ', dump, ' ', note, img);
  view.pictures.push({ img, note, href: snap.href });
  return div;
}

async function drawPictures(view) {
  for (const p of view.pictures.slice()) {
    if (view !== jobView) return;
    await loadRender(p.img, p.note, p.href);
  }
}

function addSnapshot(view, snap) {
  $('snapshots').append(snapshotBlock(view, snap));
  const p = view.pictures[view.pictures.length - 1];
  loadRender(p.img, p.note, p.href);
}

async function diagnosticsRows(id) {
  let rows = [];
  let since = '';
  for (let page = 0; page < 50; page++) {
    const body = await json('/v1/jobs/' + id + '/diagnostics' + since);
    rows = rows.concat(body.rows);
    if (body.next_since_step === null || body.next_since_step === undefined) break;
    since = '?since_step=' + body.next_since_step;
  }
  return rows;
}

async function showJob(id) {
  const view = { id, controller: new AbortController(), pictures: [], rows: [] };
  jobView = view;
  const job = await json('/v1/jobs/' + id);
  const spec = job.spec || {};
  $('job-title').textContent = 'Job ' + id + ': ' + (spec.scene || '') + (spec.dim ? ' ' + spec.dim + 'D' : '');
  if (spec.dim === 2) $('render-axis').value = 'z';
  showState(job.status, job.progress);
  showSummary(job);
  view.rows = await diagnosticsRows(id);
  plotDiagnostics(view.rows);
  const snaps = (await json('/v1/jobs/' + id + '/snapshots')).snapshots;
  $('snapshots').replaceChildren(...snaps.map((s) => snapshotBlock(view, s)));
  drawPictures(view);
  if (FINAL.has(job.status)) return;
  const seen = new Set(snaps.map((s) => s.index));
  follow('/v1/jobs/' + id + '/events', async (name, d) => {
    if (view !== jobView) return;
    if (name === 'progress') showState(null, d);
    else if (name === 'diagnostics') { view.rows.push(d); plotDiagnostics(view.rows); }
    else if (name === 'snapshot' && !seen.has(d.index)) { seen.add(d.index); addSnapshot(view, d); }
    else if (name === 'status') {
      showState(d.status, null);
      if (FINAL.has(d.status)) showSummary(await json('/v1/jobs/' + id));
    }
  }, view.controller.signal).catch(() => { /* stopped, or the job ended */ });
}

// ---- navigation ----------------------------------------------------------------

async function route() {
  showError();
  if (jobView) { jobView.controller.abort(); jobView = null; }
  const m = location.hash.match(/^#job\/([0-9a-fA-F-]+)$/);
  $('home').hidden = !!m;
  $('job').hidden = !m;
  try {
    if (m) await showJob(m[1]);
    else await Promise.all([scenes.length ? null : loadScenes(), loadJobs()]);
  } catch (e) {
    showError(e);
  }
}

function start() {
  $('token').value = token;
  $('save-token').onclick = () => {
    token = $('token').value.trim();
    if (token) localStorage.setItem(TOKEN_KEY, token); else localStorage.removeItem(TOKEN_KEY);
    for (const c of watched.values()) c.abort();
    scenes = [];
    route();
  };
  $('scene').onchange = chooseScene;
  $('dim').onchange = fillDefaults;
  $('submit').onsubmit = submitJob;
  $('render-again').onclick = () => jobView && drawPictures(jobView);
  $('job-cancel').onclick = async () => {
    try { await api('/v1/jobs/' + jobView.id + '/cancel', { method: 'POST' }); } catch (e) { showError(e); }
  };
  window.onhashchange = route;
  route();
  // New jobs from elsewhere (another tab, curl) appear within a few seconds.
  setInterval(() => { if (!jobView) loadJobs().catch(() => {}); }, 5000);
}

start();
