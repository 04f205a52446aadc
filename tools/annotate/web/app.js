// aam-annotate's page: place and drag the landmarks of each image of the
// served folder over a zoomable canvas; edits save by themselves through
// the server's JSON API (server.h), each with the version it started from,
// so a stale save is refused, never applied.
'use strict';
(() => {
  const $ = (id) => document.getElementById(id);
  const canvas = $('canvas');
  const ctx = canvas.getContext('2d');
  const kHitRadiusPx = 8;       // a press this close to a landmark drags it
  const kPointRadiusPx = 4;
  const kAutosaveDelayMs = 400;
  const kColours = { saved: '#3e3', proposal: '#f93', edited: '#ff4', none: '#ff4' };

  const app = {
    state: null,         // GET /api/state
    index: -1,           // the image shown
    image: null,         // its HTMLImageElement
    points: [],          // [[x, y], ...] in image pixels, landmark order
    version: 'none',     // of the annotation the edit started from
    readError: '',       // why the image's annotation cannot be read
    source: 'none',      // 'saved' | 'proposal' | 'edited' | 'none'
    proposalSource: '',
    dirty: false,        // edited since the last save
    conflict: '',        // set after a 409: no more saves until reload
    undo: [], redo: [],
    view: { scale: 1, ox: 0, oy: 0 },
    drafts: new Map(),   // name -> unsaved edit kept when leaving an image
    drag: null,
    hover: -1,
    spaceDown: false,
    saveTimer: null,
    saving: Promise.resolve(),
    inFlight: 0,
    loading: 0,
    editSeq: 0,
    reloadArmed: false,
  };

  function setStatus(text, kind) {
    const s = $('status');
    s.textContent = text;
    s.className = kind || '';
  }

  async function api(method, path, body) {
    const init = { method, headers: {} };
    if (body !== undefined) {
      init.headers['Content-Type'] = 'application/json';
      init.body = JSON.stringify(body);
    }
    let response;
    try {
      response = await fetch(path, init);
    } catch (e) {
      return { ok: false, status: 0, json: { error: 'the server does not answer (is aam-annotate still running?)' } };
    }
    let json = null;
    try {
      json = await response.json();
    } catch (e) {
      json = { error: 'the server sent no JSON (' + response.status + ')' };
    }
    return { ok: response.ok, status: response.status, json };
  }

  function templatePoints() { return app.state ? app.state.template.num_points : 0; }
  function current() { return app.state && app.index >= 0 ? app.state.images[app.index] : null; }

  // ---- the view ------------------------------------------------------------
  function resizeCanvas() {
    const r = canvas.getBoundingClientRect();
    const dpr = window.devicePixelRatio || 1;
    canvas.width = Math.max(1, Math.round(r.width * dpr));
    canvas.height = Math.max(1, Math.round(r.height * dpr));
    draw();
  }
  function fitView() {
    if (!app.image) return;
    const r = canvas.getBoundingClientRect();
    const s = Math.min(r.width / app.image.naturalWidth, r.height / app.image.naturalHeight) * 0.96;
    app.view.scale = s;
    app.view.ox = (r.width - app.image.naturalWidth * s) / 2;
    app.view.oy = (r.height - app.image.naturalHeight * s) / 2;
    draw();
  }
  // Canvas CSS pixels <-> image pixels.
  function toImage(cx, cy) { return [(cx - app.view.ox) / app.view.scale, (cy - app.view.oy) / app.view.scale]; }
  function toCanvas(x, y) { return [x * app.view.scale + app.view.ox, y * app.view.scale + app.view.oy]; }
  function eventPos(e) {
    const r = canvas.getBoundingClientRect();
    return [e.clientX - r.left, e.clientY - r.top];
  }
  function zoomAt(cx, cy, factor) {
    const s = Math.min(64, Math.max(0.02, app.view.scale * factor));
    const [x, y] = toImage(cx, cy);
    app.view.scale = s;
    app.view.ox = cx - x * s;
    app.view.oy = cy - y * s;
    draw();
  }

  function draw() {
    const dpr = window.devicePixelRatio || 1;
    ctx.setTransform(1, 0, 0, 1, 0, 0);
    ctx.clearRect(0, 0, canvas.width, canvas.height);
    if (!app.image) return;
    ctx.setTransform(dpr * app.view.scale, 0, 0, dpr * app.view.scale, dpr * app.view.ox, dpr * app.view.oy);
    ctx.imageSmoothingEnabled = app.view.scale < 2;
    ctx.drawImage(app.image, 0, 0);
    ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
    const pts = app.points.map(([x, y]) => toCanvas(x, y));
    const n = pts.length;
    if ($('show-mesh').checked && app.state) {
      ctx.strokeStyle = 'rgba(80, 200, 255, 0.55)';
      ctx.lineWidth = 1;
      ctx.beginPath();
      for (const [a, b, c] of app.state.triangles) {
        if (a >= n || b >= n || c >= n) continue;
        ctx.moveTo(pts[a][0], pts[a][1]);
        ctx.lineTo(pts[b][0], pts[b][1]);
        ctx.lineTo(pts[c][0], pts[c][1]);
        ctx.closePath();
      }
      ctx.stroke();
    }
    if (app.state && app.state.template.paths_known) {
      ctx.strokeStyle = 'rgba(255, 230, 80, 0.8)';
      ctx.lineWidth = 1.5;
      for (const path of app.state.template.paths) {
        const idx = path.points.filter((i) => i < n);
        if (idx.length < 2) continue;
        ctx.beginPath();
        ctx.moveTo(pts[idx[0]][0], pts[idx[0]][1]);
        for (const i of idx.slice(1)) ctx.lineTo(pts[i][0], pts[i][1]);
        if (path.closed && idx.length === path.points.length) ctx.closePath();
        ctx.stroke();
      }
    }
    const colour = kColours[app.source] || kColours.none;
    for (let i = 0; i < n; ++i) {
      ctx.beginPath();
      ctx.arc(pts[i][0], pts[i][1], kPointRadiusPx, 0, 2 * Math.PI);
      ctx.fillStyle = colour;
      ctx.fill();
      ctx.lineWidth = i === app.hover ? 2.5 : 1;
      ctx.strokeStyle = i === app.hover ? '#fff' : '#000';
      ctx.stroke();
      if (app.view.scale > 1.5 || i === app.hover) {
        ctx.fillStyle = '#fff';
        ctx.font = '11px sans-serif';
        ctx.fillText(String(i), pts[i][0] + 6, pts[i][1] - 6);
      }
    }
  }

  // ---- the side panel ------------------------------------------------------
  function landmarkName(i) {
    const names = app.state ? app.state.template.names : [];
    return names && names[i] ? names[i] : 'landmark ' + i;
  }
  function updateInfo() {
    const img = current();
    const n = templatePoints();
    const info = $('info');
    info.textContent = '';
    const line = (text) => { const d = document.createElement('div'); d.textContent = text; info.appendChild(d); };
    if (!app.state) return;
    const annotated = app.state.images.filter((e) => e.annotated).length;
    line(app.state.folder);
    line(annotated + ' of ' + app.state.images.length + ' images annotated');
    line('template: ' + (n ? n + ' landmarks' : 'not defined yet') + ' (' + app.state.template.source + ')');
    if (app.state.model) line('seed model: ' + app.state.model + (app.state.seed_used ? '' : ' (not used: other points)'));
    if (img) {
      line('image: ' + img.name + ' (' + img.width + 'x' + img.height + ')');
      const state = app.readError ? 'unreadable annotation' : app.source === 'saved' ? 'saved' :
        app.source === 'proposal' ? 'proposal (' + app.proposalSource + '), not saved: drag the wrong points, Enter accepts' :
        app.dirty ? 'edited, not saved yet' : 'not annotated';
      line(state);
    }
    const pi = $('point-info');
    if (n && app.points.length < n) pi.textContent = 'next: ' + landmarkName(app.points.length) + ' (' + app.points.length + ' of ' + n + ' placed)';
    else if (!n) pi.textContent = app.points.length + ' landmarks placed: save (Enter) to define the template';
    else pi.textContent = app.hover >= 0 ? landmarkName(app.hover) : 'all ' + n + ' landmarks placed';
    const w = $('warnings');
    w.textContent = '';
    for (const text of app.state.warnings.concat(img && img.error ? [img.error] : [])) {
      const d = document.createElement('div');
      d.textContent = text;
      w.appendChild(d);
    }
    $('undo').disabled = app.undo.length === 0;
    $('redo').disabled = app.redo.length === 0;
  }
  function fillSelect() {
    const sel = $('image-select');
    sel.textContent = '';
    app.state.images.forEach((e, i) => {
      const o = document.createElement('option');
      o.value = String(i);
      o.textContent = (e.error ? '! ' : e.annotated ? '\u2713 ' : '  ') + e.name;
      sel.appendChild(o);
    });
    if (app.index >= 0) sel.value = String(app.index);
  }

  // ---- loading -------------------------------------------------------------
  async function loadState() {
    const r = await api('GET', '/api/state');
    if (!r.ok) {
      setStatus(r.json.error, 'error');
      return false;
    }
    const name = current() ? current().name : null;
    app.state = r.json;
    if (name) app.index = app.state.images.findIndex((e) => e.name === name);
    $('video-tools').hidden = !app.state.video;
    fillSelect();
    updateInfo();
    return true;
  }

  function keepDraft() {
    const img = current();
    if (!img) return;
    if (app.dirty && !app.readError)
      app.drafts.set(img.name, { points: app.points, version: app.version, source: app.source, undo: app.undo,
                                 redo: app.redo, conflict: app.conflict });
    else app.drafts.delete(img.name);
  }

  async function showImage(i) {
    if (!app.state || i < 0 || i >= app.state.images.length) return;
    await flushSave();
    keepDraft();
    app.index = i;
    const img = current();
    location.replace('#' + encodeURIComponent(img.name));
    $('image-select').value = String(i);
    app.loading++;
    try {
      const image = new Image();
      image.src = '/api/image/' + encodeURIComponent(img.name);
      try {
        await image.decode();
      } catch (e) {
        setStatus(img.name + ': the browser cannot show this image', 'error');
        return;
      }
      if (current() !== img) return;
      const sizeChanged = !app.image || app.image.naturalWidth !== image.naturalWidth || app.image.naturalHeight !== image.naturalHeight;
      app.image = image;
      Object.assign(app, { points: [], undo: [], redo: [], dirty: false, conflict: '', readError: '', source: 'none',
                           version: 'none', hover: -1, reloadArmed: false, proposalSource: '' });
      const draft = app.drafts.get(img.name);
      if (draft) {
        Object.assign(app, { points: draft.points, version: draft.version, source: draft.source, undo: draft.undo,
                             redo: draft.redo, conflict: draft.conflict, dirty: true });
        setStatus(img.name + ': your unsaved edit is back' + (draft.conflict ? ' (' + draft.conflict + ')' : ''), draft.conflict ? 'error' : '');
      } else {
        await readAnnotation(img);
      }
      if (sizeChanged || !app.view.scale) fitView(); else draw();
      updateInfo();
    } finally {
      app.loading--;
    }
  }

  async function readAnnotation(img) {
    const r = await api('GET', '/api/annotation/' + encodeURIComponent(img.name));
    if (!r.ok) {
      setStatus(r.json.error, 'error');
      return;
    }
    app.version = r.json.version;
    if (r.json.error) {
      app.readError = r.json.error;
      setStatus(r.json.error + ' \u2014 not overwritten: fix or remove the file, then reload', 'error');
      return;
    }
    if (r.json.points) {
      app.points = r.json.points;
      app.source = 'saved';
      setStatus(img.name + ': saved annotation', '');
      return;
    }
    setStatus(img.name + ': not annotated yet', '');
    requestProposal(img);
  }

  async function requestProposal(img) {
    app.loading++;
    try {
      const r = await api('GET', '/api/proposal/' + encodeURIComponent(img.name));
      // Only if the user has not started on this image meanwhile.
      if (current() !== img || app.points.length || app.dirty || !r.ok || !r.json.points) return;
      if (templatePoints() && r.json.points.length !== templatePoints()) return;
      // A proposal may reach past the border (flow from an image of another
      // size, a model fitted at the edge): clamped, so it can be saved.
      app.points = r.json.points.map(clampToImage);
      app.source = 'proposal';
      app.proposalSource = r.json.source;
      setStatus(img.name + ': proposal from ' + r.json.source + ' \u2014 drag the wrong points; Enter accepts it', '');
      draw();
      updateInfo();
    } finally {
      app.loading--;
    }
  }

  // ---- editing -------------------------------------------------------------
  function edit(apply) {
    if (app.readError) {
      setStatus(app.readError + ' \u2014 this image cannot be edited until the file is fixed', 'error');
      return false;
    }
    app.undo.push(app.points.map((p) => p.slice()));
    app.redo = [];
    apply();
    changed();
    return true;
  }
  function changed() {
    app.dirty = true;
    app.source = 'edited';
    app.editSeq++;
    scheduleSave();
    draw();
    updateInfo();
  }
  function undo() {
    if (!app.undo.length) return;
    app.redo.push(app.points);
    app.points = app.undo.pop();
    changed();
  }
  function redo() {
    if (!app.redo.length) return;
    app.undo.push(app.points);
    app.points = app.redo.pop();
    changed();
  }

  // ---- saving --------------------------------------------------------------
  function scheduleSave() {
    clearTimeout(app.saveTimer);
    app.saveTimer = null;
    const n = templatePoints();
    // Saves by itself once complete; without a template, only on request
    // (the first save defines the template's landmark count).
    if (!n || app.points.length !== n || app.conflict) return;
    app.saveTimer = setTimeout(() => { app.saveTimer = null; save(); }, kAutosaveDelayMs);
  }
  async function flushSave() {
    if (app.saveTimer) {
      clearTimeout(app.saveTimer);
      app.saveTimer = null;
      save();
    }
    await app.saving;
  }
  function save() {
    app.saving = app.saving.then(doSave);
    return app.saving;
  }
  async function doSave() {
    const img = current();
    if (!img) return;
    if (app.readError) { setStatus(app.readError + ' \u2014 not overwritten', 'error'); return; }
    if (app.conflict) { setStatus(app.conflict, 'error'); return; }
    const n = templatePoints();
    if (!app.points.length || (n && app.points.length !== n)) {
      setStatus('place all ' + n + ' landmarks first (' + app.points.length + ' placed)', 'error');
      return;
    }
    if (!app.dirty && app.source === 'saved') return;
    const seq = app.editSeq;
    const points = app.points.map((p) => p.slice());
    app.inFlight++;
    setStatus('saving ' + img.name + ' ...', 'busy');
    const r = await api('PUT', '/api/annotation/' + encodeURIComponent(img.name), { points, version: app.version });
    app.inFlight--;
    if (current() !== img) return;
    if (r.ok) {
      app.version = r.json.version;
      img.annotated = true;
      img.version = r.json.version;
      if (app.editSeq === seq) {
        app.dirty = false;
        app.source = 'saved';
      }
      app.drafts.delete(img.name);
      setStatus('saved ' + img.name + ' (.asf and .pts)', 'ok');
      if (!n) await loadState();  // the first save defined the template
      fillSelect();
    } else if (r.status === 409) {
      app.conflict = r.json.error;
      setStatus(r.json.error + ' \u2014 your points are kept here; press reload to see the saved version', 'error');
    } else {
      setStatus('not saved: ' + r.json.error + ' \u2014 your points are kept here', 'error');
    }
    draw();
    updateInfo();
  }

  async function reload() {
    const img = current();
    if (!img) return;
    if (app.dirty && !app.reloadArmed) {
      app.reloadArmed = true;
      setStatus('press reload again to drop your unsaved edit of ' + img.name + ' and read the file', 'error');
      return;
    }
    app.drafts.delete(img.name);
    app.dirty = false;
    await loadState();
    const i = app.state.images.findIndex((e) => e.name === img.name);
    app.index = -1;
    await showImage(i >= 0 ? i : 0);
  }

  async function suggest() {
    await flushSave();
    setStatus('asking for the next suggested image ...', 'busy');
    const r = await api('GET', '/api/suggest?count=1');
    if (!r.ok) { setStatus(r.json.error, 'error'); return; }
    if (!r.json.images.length) { setStatus('nothing to suggest: every image is annotated', 'ok'); return; }
    await showImage(app.state.images.findIndex((e) => e.name === r.json.images[0]));
  }

  async function addFrame() {
    const n = parseInt($('frame-number').value, 10);
    if (!(n >= 0)) { setStatus('give a frame number (0 or more)', 'error'); return; }
    setStatus('extracting frame ' + n + ' ...', 'busy');
    app.loading++;
    try {
      const r = await api('POST', '/api/frames', { frames: [n] });
      if (!r.ok || r.json.error) { setStatus(r.json.error, 'error'); return; }
      await loadState();
      const name = 'frame_' + String(n).padStart(5, '0') + '.png';
      await showImage(app.state.images.findIndex((e) => e.name === name));
      setStatus('frame ' + n + (r.json.added.length ? ' added' : ' was there already'), 'ok');
    } finally {
      app.loading--;
    }
  }

  // ---- input ---------------------------------------------------------------
  function hitTest(cx, cy) {
    let best = -1, bestD = kHitRadiusPx;
    app.points.forEach(([x, y], i) => {
      const [px, py] = toCanvas(x, y);
      const d = Math.hypot(px - cx, py - cy);
      if (d <= bestD) { best = i; bestD = d; }
    });
    return best;
  }
  function clampToImage([x, y]) {
    return [Math.min(app.image.naturalWidth, Math.max(0, x)), Math.min(app.image.naturalHeight, Math.max(0, y))];
  }

  canvas.addEventListener('contextmenu', (e) => e.preventDefault());
  canvas.addEventListener('mousedown', (e) => {
    if (!app.image) return;
    canvas.focus();
    const [cx, cy] = eventPos(e);
    const pan = () => { app.drag = { kind: 'pan', cx, cy, ox: app.view.ox, oy: app.view.oy }; };
    if (e.button !== 0 || app.spaceDown) { pan(); return; }
    const hit = hitTest(cx, cy);
    if (hit >= 0) {
      app.drag = { kind: 'point', i: hit, before: app.points.map((p) => p.slice()), moved: false };
      return;
    }
    const n = templatePoints();
    const [x, y] = toImage(cx, cy);
    const inside = x >= 0 && y >= 0 && x <= app.image.naturalWidth && y <= app.image.naturalHeight;
    if (inside && (!n || app.points.length < n)) {
      edit(() => { app.points = app.points.concat([[x, y]]); });
      return;
    }
    pan();
  });
  window.addEventListener('mousemove', (e) => {
    const [cx, cy] = eventPos(e);
    if (app.drag && app.drag.kind === 'pan') {
      app.view.ox = app.drag.ox + cx - app.drag.cx;
      app.view.oy = app.drag.oy + cy - app.drag.cy;
      draw();
    } else if (app.drag && app.drag.kind === 'point') {
      app.points[app.drag.i] = clampToImage(toImage(cx, cy));
      app.drag.moved = true;
      if (app.saveTimer) { clearTimeout(app.saveTimer); app.saveTimer = null; }
      draw();
    } else if (e.target === canvas) {
      const h = hitTest(cx, cy);
      if (h !== app.hover) { app.hover = h; draw(); updateInfo(); }
    }
  });
  window.addEventListener('mouseup', () => {
    const d = app.drag;
    app.drag = null;
    if (d && d.kind === 'point' && d.moved && !app.readError) {
      app.undo.push(d.before);
      app.redo = [];
      changed();
    } else if (d && d.kind === 'point' && app.readError) {
      app.points = d.before;
      draw();
    }
  });
  canvas.addEventListener('wheel', (e) => {
    e.preventDefault();
    const [cx, cy] = eventPos(e);
    zoomAt(cx, cy, Math.pow(1.15, -Math.sign(e.deltaY)));
  }, { passive: false });

  document.addEventListener('keydown', (e) => {
    const t = e.target;
    if (t && (t.tagName === 'INPUT' || t.tagName === 'SELECT')) return;
    const ctrl = e.ctrlKey || e.metaKey;
    const k = e.key;
    let handled = true;
    if (ctrl && (k === 'z' || k === 'Z') && !e.shiftKey) undo();
    else if (ctrl && (k === 'y' || ((k === 'z' || k === 'Z') && e.shiftKey))) redo();
    else if (ctrl && k === 's') save();
    else if (k === 'Enter') { app.dirty = true; save(); }
    else if (k === 'ArrowRight' || k === 'PageDown') showImage(app.index + 1);
    else if (k === 'ArrowLeft' || k === 'PageUp') showImage(app.index - 1);
    else if (k === 'Backspace' || k === 'Delete') { if (app.points.length) edit(() => { app.points = app.points.slice(0, -1); }); }
    else if (k === '+' || k === '=') zoomAt(canvas.clientWidth / 2, canvas.clientHeight / 2, 1.25);
    else if (k === '-') zoomAt(canvas.clientWidth / 2, canvas.clientHeight / 2, 0.8);
    else if (k === '0') fitView();
    else if (k === 's' || k === 'S') suggest();
    else if (k === 'r' || k === 'R') reload();
    else if (k === ' ') app.spaceDown = true;
    else handled = false;
    if (handled) e.preventDefault();
  });
  document.addEventListener('keyup', (e) => { if (e.key === ' ') app.spaceDown = false; });

  $('prev').onclick = () => showImage(app.index - 1);
  $('next').onclick = () => showImage(app.index + 1);
  $('image-select').onchange = (e) => showImage(parseInt(e.target.value, 10));
  $('undo').onclick = undo;
  $('redo').onclick = redo;
  $('save').onclick = () => { app.dirty = true; save(); };
  $('reload').onclick = reload;
  $('fit').onclick = fitView;
  $('suggest').onclick = suggest;
  $('add-frame').onclick = addFrame;
  $('show-mesh').onchange = draw;
  window.addEventListener('resize', resizeCanvas);
  window.addEventListener('beforeunload', (e) => {
    keepDraft();
    if (app.dirty || app.drafts.size) { e.preventDefault(); e.returnValue = ''; }
  });

  // For the browser test (tests/annotate): where an image pixel is on the
  // screen, and whether the page has settled.
  window.aamAnnotate = {
    imageToClient(x, y) {
      const r = canvas.getBoundingClientRect();
      const [cx, cy] = toCanvas(x, y);
      return { x: r.left + cx, y: r.top + cy };
    },
    idle() { return !app.loading && !app.saveTimer && !app.inFlight && !app.drag; },
    points() { return app.points.map((p) => p.slice()); },
    name() { return current() ? current().name : null; },
    status() { return $('status').textContent; },
    source() { return app.source; },
  };

  (async () => {
    resizeCanvas();
    if (!(await loadState())) return;
    if (!app.state.images.length) { setStatus('the folder holds no images', 'error'); return; }
    const wanted = decodeURIComponent(location.hash.slice(1));
    let i = app.state.images.findIndex((e) => e.name === wanted);
    if (i < 0) i = Math.max(0, app.state.images.findIndex((e) => !e.annotated && !e.error));
    await showImage(i);
  })();
})();
