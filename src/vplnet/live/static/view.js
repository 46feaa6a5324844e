// The vplnet live view's script (served as /view.js; the page's CSP allows no other).
// It keeps the server-rendered page current from the WebSocket /ws (the state as JSON,
// the frame and the window as binary messages) and sends the controls' input as POSTs
// (the login cookie carries the per-run token).  Every text from the model or the caller is written with
// textContent (a text node), never as HTML.
"use strict";
(function () {
  const meta = (name) => {
    const m = document.querySelector('meta[name="' + name + '"]');
    return m ? m.getAttribute('content') : null;
  };
  const CONFIG = JSON.parse(meta('vplnet-config') || '{}');
  // the controls are on the page only for a logged-in browser (the printed URL set its
  // HttpOnly cookie, which every POST carries); the page never holds the token
  const CONTROLS = !!CONFIG.controls;
  const C = CONFIG.colours || {};
  const $ = (id) => document.getElementById(id);
  const rgb = (c) => 'rgb(' + c.map(Number).join(',') + ')';
  const text = (id, v) => { const e = $(id); if (e) e.textContent = String(v == null ? '' : v); };
  const fix = (v, d) => (Number.isFinite(Number(v)) ? Number(v).toFixed(d) : '-');
  let colours = {};

  function bars(channels) {
    const box = document.createDocumentFragment();
    for (const c of channels) {
      const col = c.winner ? C.winner : C[c.group];
      const w = Math.max(0, Math.min(1.5, Number(c.value))) * CONFIG.bar_px;
      const row = document.createElement('div');
      row.className = 'row';
      const name = document.createElement('span');
      name.className = 'name';
      name.textContent = String(c.name);
      const bar = document.createElement('span');
      bar.className = 'bar';
      bar.style.width = w.toFixed(0) + 'px';
      if (col) bar.style.background = rgb(col);
      row.append(name, bar, document.createTextNode(' ' + fix(c.value, 2)));
      box.append(row);
    }
    return box;
  }

  function strip(entries) {
    const box = document.createDocumentFragment();
    for (const [ago, scene] of entries) {
      const t = document.createElement('span');
      t.className = 'tick';
      t.style.left = (100 * (1 - Number(ago) / CONFIG.strip_s)).toFixed(2) + '%';
      const col = scene ? (colours[scene] || [128, 128, 128]) : C.rejected;
      t.style.background = rgb(col);
      t.title = scene ? String(scene) : 'rejected';
      box.append(t);
    }
    return box;
  }

  function arrow(m) {
    const line = $('arrow-line'), dot = $('arrow-dot');
    if (!line) return;
    let stop = !m || m.zero, x2 = 0, y2 = 0, z = 0;
    if (!stop) {
      const [vx, vy, vz] = m.linear.map(Number);
      const limit = Number(m.limit) || Math.max(Math.abs(vx), Math.abs(vy), Math.abs(vz), 1e-9);
      const r = Math.hypot(vx, vy);
      z = Math.abs(vz) <= 1e-12 ? 0 : (vz > 0 ? 1 : -1);
      if (r > 1e-12) {
        const len = 15 + 35 * Math.min(1, r / limit);
        x2 = -vy / r * len; y2 = -vx / r * len;
      }
    }
    line.setAttribute('x2', x2.toFixed(2));
    line.setAttribute('y2', y2.toFixed(2));
    line.setAttribute('visibility', stop || (x2 === 0 && y2 === 0) ? 'hidden' : 'visible');
    dot.setAttribute('visibility', stop ? 'visible' : 'hidden');
    text('arrow-z', z > 0 ? '\u25b2 z up' : (z < 0 ? '\u25bc z down' : ''));
  }

  function show(s) {
    colours = s.colours || colours;
    // a frame without a loop (a collection run): the parts only a loop fills are hidden
    document.body.classList.toggle('frame-mode', s.mode === 'frame');
    text('label', s.label);
    const label = $('label');
    if (label) {
      label.classList.toggle('ok', !!s.recognised);
      label.classList.toggle('rej', !s.recognised);
    }
    text('margin', fix(s.margin, 2));
    text('threshold', fix(s.margin_threshold, 2));
    for (const k of ['reason', 'command', 'phase', 'n', 'age', 'cue', 'robot', 'active',
                     'deadman']) text(k, s[k]);
    text('robot-status', s.robot_status);
    text('link', s.link);
    if ($('link')) $('link').className = String(s.link);
    if ($('deadman')) $('deadman').className = s.deadman_tripped ? 'trip' : '';
    text('fps', fix(s.fps, 1));
    text('latency', fix(s.latency_ms, 2));
    text('latency-median', fix(s.latency_ms_median, 2));
    text('status-text', s.status_text);
    if ($('bars')) $('bars').replaceChildren(bars(s.channels || []));
    if ($('strip')) $('strip').replaceChildren(strip(s.strip || []));
    arrow(s.motion);
    const [fw, fh] = s.frame_size.map(Number);
    const r = $('rect'), frame = $('frame');
    if (r && fw > 0 && fh > 0) {
      r.style.left = (100 * s.rect[0] / fw) + '%';
      r.style.top = (100 * s.rect[1] / fh) + '%';
      r.style.width = (100 * s.rect[2] / fw) + '%';
      r.style.height = (100 * s.rect[3] / fh) + '%';
      frame.style.height = Math.round(CONFIG.frame_px * fh / fw) + 'px';
    }
    if ($('window')) $('window').className = s.has_window ? '' : 'none';
    const held = new Set(s.held || []);
    for (const b of document.querySelectorAll('button.cls')) {
      b.classList.toggle('held', held.has(b.dataset.label) || pressed.has(b.dataset.label));
      const n = (s.counts || {})[b.dataset.label];
      const span = b.querySelector('.count');
      if (span) span.textContent = n == null ? '' : String(n);
    }
    for (const b of document.querySelectorAll('button.stab'))
      b.classList.toggle('selected', b.dataset.label === s.stability_selected);
  }

  // -- the frame and the window: the latest only, as blob: URLs -------------------------
  const urls = {};
  function image(id, bytes, type) {
    const img = $(id);
    if (!img) return;
    const url = URL.createObjectURL(new Blob([bytes], {type: type}));
    const old = urls[id];
    urls[id] = url;
    img.src = url;
    if (old) setTimeout(() => URL.revokeObjectURL(old), 1000);
  }

  let socket = null, retry = 500;
  function connect() {
    const ws = new WebSocket((location.protocol === 'https:' ? 'wss://' : 'ws://') +
                             location.host + '/ws');
    ws.binaryType = 'arraybuffer';
    socket = ws;
    ws.addEventListener('open', () => { retry = 500; text('conn', 'live (WebSocket)'); });
    ws.addEventListener('message', (ev) => {
      if (typeof ev.data === 'string') {
        try { show(JSON.parse(ev.data)); } catch (e) { text('conn', 'bad state: ' + e); }
        return;
      }
      const tag = new Uint8Array(ev.data, 0, 1)[0];
      const body = ev.data.slice(1);
      if (tag === 0x46) image('img', body, 'image/jpeg');
      else if (tag === 0x57) image('window', body, 'image/png');
    });
    ws.addEventListener('close', () => {
      text('conn', 'disconnected; reconnecting');
      setTimeout(connect, retry);
      retry = Math.min(retry * 2, 5000);
    });
  }
  connect();

  // -- controls: press / hold / release, one POST at a time, in order -------------------
  // A press the caller refuses (409: "one class at a time") is not held: the button is
  // shown released at once and its release is not sent (the server never held it).
  const pressed = new Map();  // label -> the number of its press (a later press is not undone)
  let presses = 0;
  let chain = Promise.resolve();
  function send(action, label, refused) {
    chain = chain.then(() => fetch('/input', {
      method: 'POST', cache: 'no-store', credentials: 'same-origin',
      headers: {'Content-Type': 'application/json'},
      body: JSON.stringify({action: action, label: label}),
    }).then(async (r) => {
      if (r.status === 409 && refused) refused();
      text('input-error', r.ok ? '' : (r.status + ': ' + await r.text()));
    }).catch((e) => text('input-error', 'input not sent: ' + e)));
    return chain;
  }
  function press(label) {
    if (pressed.has(label)) return;
    const n = ++presses;
    pressed.set(label, n);
    const b = buttonFor(label);
    if (b) b.classList.add('held');
    send('press', label, () => {
      if (pressed.get(label) !== n) return;  // released (and maybe pressed again) since
      pressed.delete(label);
      if (b) b.classList.remove('held');
    });
  }
  function release(label) {
    if (!pressed.has(label)) return;
    pressed.delete(label);
    const b = buttonFor(label);
    if (b) b.classList.remove('held');
    send('release', label);
  }
  function releaseAll() { for (const l of Array.from(pressed.keys())) release(l); }
  function buttonFor(label) {
    for (const b of document.querySelectorAll('button.cls'))
      if (b.dataset.label === label) return b;
    return null;
  }
  if (CONTROLS) {
    for (const b of document.querySelectorAll('button.cls')) {
      const label = b.dataset.label;
      b.addEventListener('pointerdown', (ev) => {
        if (ev.button !== 0) return;
        ev.preventDefault();
        try { b.setPointerCapture(ev.pointerId); } catch (e) {}
        press(label);
      });
      for (const type of ['pointerup', 'pointercancel', 'lostpointercapture'])
        b.addEventListener(type, () => release(label));
      b.addEventListener('contextmenu', (ev) => ev.preventDefault());
    }
    for (const b of document.querySelectorAll('button.stab'))
      b.addEventListener('click', () => send('stability', b.dataset.label));
    for (const b of document.querySelectorAll('button.act'))
      b.addEventListener('click', () => send('button', b.dataset.label));
    const keys = {};
    for (const b of document.querySelectorAll('button[data-key]'))
      if (b.dataset.key) keys[b.dataset.key] = b;
    document.addEventListener('keydown', (ev) => {
      if (ev.repeat || ev.ctrlKey || ev.metaKey || ev.altKey) return;
      const b = keys[String(ev.key).toLowerCase()];
      if (!b) return;
      ev.preventDefault();
      if (b.classList.contains('cls')) press(b.dataset.label);
      else b.click();
    });
    document.addEventListener('keyup', (ev) => {
      const b = keys[String(ev.key).toLowerCase()];
      if (b && b.classList.contains('cls')) release(b.dataset.label);
    });
    // a held button never sticks: leaving the page, hiding it or losing the focus releases
    window.addEventListener('blur', releaseAll);
    window.addEventListener('pagehide', releaseAll);
    document.addEventListener('visibilitychange', () => {
      if (document.visibilityState !== 'visible') releaseAll();
    });
  }
})();
