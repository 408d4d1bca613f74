// app.js: the browser client of the live sword fight (gfnn serve; protocol: docs/live.md).
//
// Wires the parts together: the start panel and its WebSocket (protocol.js), the three.js
// scene (scene.js), the interpolated character (playback.js), the player's input, mouse or
// WebXR (input.js), and the HUD and summary (hud.js). One render loop
// (renderer.setAnimationLoop) draws at the screen's or the headset's rate and, in a human
// fight, sends `track` at that rate, at most 90 per second.
//
// window.__gfnn exposes counts and the last messages for tests and for the console.

import { VRButton } from './vendor/VRButton.js';
import { Arena, THREE } from './scene.js';
import { Connection, CM, TRACK_MAX_HZ, device, wsUrl } from './protocol.js';
import { Playback } from './playback.js';
import { DesktopInput, R_Y180, XRInput, installFloorSpace } from './input.js';
import { Hud, SummaryPanel } from './hud.js';

const $ = (id) => document.getElementById(id);

const ui = {
  form: $('start-form'), start: $('btn-start'), stop: $('btn-stop'), reconnect: $('btn-reconnect'),
  status: $('status'), error: $('error'), panel: $('panel'), view: $('hud-view'),
};

// ?quality=low: no antialiasing and no shadows (software GL, slow machines, tests)
const params = new URLSearchParams(window.location.search);
const arena = new Arena($('viewport'), { low: params.get('quality') === 'low' });
const playback = new Playback(25);
const hud = new Hud();
const summary = new SummaryPanel();
const desktop = new DesktopInput(window);
const xrInput = new XRInput(arena.renderer, arena.scene);

const app = {
  conn: null,
  ready: null,          // the ready message of the current fight
  fighting: false,      // between ready and end
  mode: 'human',        // the current (or selected) player: 'human' | 'bot'
  hand: 'right',
  swordCm: 92,
  lastTrackMs: -1e9,
  lastHudMs: 0,
  lastNow: null,
  lastEnd: '',          // status note about the previous fight
  pending: null,        // the options of a start sent and not yet answered (ready or error)
  starting: false,      // between a submit and its start message (connecting)
  viewFor: null,        // the player kind the view was last chosen for
  trackPauseUntil: 0,   // entering or leaving VR, or a recentring: devices sent as untracked until then (ms)
};

/** The server's limit on a fight's length (protocol.py MAX_SECONDS). */
const MAX_SECONDS = { human: 3600, bot: 600 };

// ------------------------------------------------------------------------------ debug

const debug = {
  frames: 0, tracks: 0, errors: [], ignored: 0, ready: null, end: null, lastFrame: null,
  closes: [], view: () => arena.view, connection: () => (app.conn ? app.conn.state : 'none'),
  hand: () => app.hand,
  get sample() { return playback.out; },   // replaced by playback.reset() at every ready
  localSword: null, arena,
};
window.__gfnn = debug;

// ------------------------------------------------------------------------------ form

function formOptions() {
  const f = new FormData(ui.form);
  const int = (k, d) => {
    const v = Math.round(Number(f.get(k)));
    return Number.isFinite(v) ? v : d;
  };
  const opts = {
    player: f.get('player') === 'bot' ? 'bot' : 'human',
    condition: String(f.get('condition') || 'A'),
    bot: String(f.get('bot') || 'steady'),
    seed: Math.min(2147483647, Math.max(0, int('seed', 0))),
  };
  opts.seconds = Math.min(MAX_SECONDS[opts.player], Math.max(1, int('seconds', 120)));
  if (opts.player === 'human') {
    opts.hand = f.get('hand') === 'left' ? 'left' : 'right';
    opts.height_cm = Math.min(220, Math.max(120, int('height_cm', 175)));
  }
  return opts;
}

function syncForm() {
  const bot = ui.form.elements.player.value === 'bot';
  for (const el of ui.form.querySelectorAll('.bot-only')) el.classList.toggle('off', !bot);
  for (const el of ui.form.querySelectorAll('.human-only')) el.classList.toggle('off', bot);
  ui.form.elements.seconds.max = String(MAX_SECONDS[bot ? 'bot' : 'human']);
  if (!app.fighting && !app.pending) {   // a start in flight keeps the options it sent
    app.mode = bot ? 'bot' : 'human';
    const o = formOptions();
    app.hand = o.hand || 'right';
    desktop.configure({ hand: app.hand, heightCm: o.height_cm || 175, swordCm: app.swordCm });
    if (app.viewFor !== app.mode) setView(bot ? 'orbit' : 'first');   // only when the player kind changes
    app.viewFor = app.mode;
  }
}

function setStatus(text, cls = '') {
  ui.status.textContent = text;
  ui.status.className = `status ${cls}`;
}

function showError(text) {
  ui.error.hidden = !text;
  ui.error.textContent = text || '';
}

function setButtons() {
  const open = app.conn && app.conn.isOpen;
  ui.start.disabled = app.fighting || !!app.pending || !!app.starting;
  ui.stop.disabled = !app.fighting || !open;
  ui.reconnect.hidden = !!open || (app.conn && app.conn.state === 'connecting');
}

function setView(view) {
  arena.setView(view);
  ui.view.textContent = arena.view === 'first' ? 'first person' : 'orbit';
}

// ------------------------------------------------------------------------------ connection

function connect() {
  if (app.conn) app.conn.close();
  app.ready = null;       // a new connection has no fight yet (a refused start must free Start)
  app.pending = null;
  const conn = new Connection(wsUrl(), {
    onOpen: () => {
      setStatus(`connected to ${conn.url}${app.lastEnd ? ` · ${app.lastEnd}` : ''}`, 'ok');
      setButtons();
    },
    onClose: (code, reason) => onClose(conn, code, reason),
    onReady: (msg) => onReady(conn, msg),
    onFrame: (msg, now) => onFrame(conn, msg, now),
    onEnd: (msg) => onEnd(conn, msg),
    onError: (msg) => { if (conn === app.conn) onServerError(msg); },   // a replaced connection's is stale
    onIgnored: () => { debug.ignored++; },
  });
  app.conn = conn;
  setStatus(`connecting to ${conn.url} …`);
  setButtons();
  return conn.open().catch(() => conn);
}

async function startFight(ev) {
  if (ev) ev.preventDefault();
  if (app.fighting || app.starting) return;   // a second submit while connecting starts nothing
  app.starting = true;
  ui.start.disabled = true;
  try {
    await sendStart();
  } finally {
    app.starting = false;
    if (!app.pending) setButtons();
  }
}

async function sendStart() {
  showError('');
  summary.hide();
  // one fight per connection: a used (or closed) connection is replaced
  if (app.conn && app.conn.state === 'connecting') await app.conn.opening.catch(() => null);
  if (!app.conn || !app.conn.isOpen || app.conn.started) await connect();
  const conn = app.conn;
  if (!conn.isOpen) {
    showError('cannot reach the server: is `gfnn serve` running?');
    return;
  }
  app.lastEnd = '';
  const opts = formOptions();
  app.mode = opts.player;
  app.hand = opts.hand || 'right';
  app.pending = opts;
  conn.start(opts);
  setStatus(`start sent (${opts.player}, condition ${opts.condition}) …`);
}

function stopFight() {
  if (app.conn && app.conn.stop()) setStatus('stop sent …');
}

function onReady(conn, msg) {
  if (conn !== app.conn) return;
  app.ready = msg;
  debug.ready = msg;
  debug.end = null;
  debug.frames = 0;
  app.fighting = true;
  app.mode = msg.player === 'bot' ? 'bot' : (msg.player === 'human' ? 'human' : app.mode);
  app.swordCm = Number.isFinite(msg.sword_cm) ? msg.sword_cm : 92;
  const opts = app.pending || formOptions();   // what was sent, not what the form says now
  app.pending = null;
  app.hand = opts.hand || 'right';
  const height = app.mode === 'human' ? (opts.height_cm || 175) : 175;
  desktop.configure({ hand: app.hand, heightCm: height, swordCm: app.swordCm });
  arena.player.heightCm = height;
  playback.reset(msg.fps);
  arena.onReady(msg);
  hud.reset(msg);
  setView(app.mode === 'human' ? 'first' : 'orbit');
  const d = Number.isFinite(msg.distance_cm) ? msg.distance_cm.toFixed(0) : '?';
  setStatus(`fighting: ${app.mode}, condition ${msg.condition}, seed ${msg.seed}, D = ${d} cm`, 'ok');
  hud.log(`ready: ${app.mode} ${msg.condition} seed ${msg.seed}, ${msg.seconds} s`, null, 'ev-info');
  setButtons();
}

function onFrame(conn, msg, now) {
  if (conn !== app.conn || !app.ready) return;
  debug.frames++;
  debug.lastFrame = msg;
  playback.push(msg, now);
  hud.frame(msg, debug.frames);
  if (Array.isArray(msg.flashes)) {
    const when = now + playback.delay * 1000;   // in step with the (delayed) character
    for (const f of msg.flashes) {
      if (!f || typeof f !== 'object') continue;
      const at = Array.isArray(f.at) && f.at.length >= 3 && f.at.slice(0, 3).every(Number.isFinite)
        ? f.at : null;
      arena.flashes.spawn(String(f.kind), at, when);
      if (app.mode === 'human' && arena.view === 'first' && f.kind === 'hit_landed') hud.screenFlash(f.kind);
    }
  }
}

function onEnd(conn, msg) {
  if (conn !== app.conn) return;
  debug.end = msg;
  app.fighting = false;
  const last = debug.lastFrame && debug.lastFrame.score;
  summary.show(msg, last);
  app.lastEnd = `last fight over (${msg.reason || '?'})`;
  hud.log(`end: ${msg.reason || '?'}`, null, 'ev-info');
  endXR();   // the summary is on the page, which a headset does not show
  // one fight per connection: open the next one now, so that Start is ready
  connect();
}

/** Leave an immersive session (the fight is over, or its connection is gone). */
function endXR() {
  const s = arena.renderer.xr.getSession && arena.renderer.xr.getSession();
  if (s) s.end().catch(() => null);
}

function onServerError(msg) {
  const text = typeof msg.message === 'string' ? msg.message : JSON.stringify(msg);
  debug.errors.push(text);
  if (debug.errors.length > 50) debug.errors.shift();
  showError(`server: ${text}`);
  hud.log(`error: ${text}`, null, 'ev-error');
  if (!app.ready) {               // start refused: let the user fix the form
    app.pending = null;
    setButtons();
    setStatus('start refused by the server (its message is above)', 'bad');
  }
}

function onClose(conn, code, reason) {
  debug.closes.push({ code, reason });
  if (conn !== app.conn) return;
  app.pending = null;
  if (app.fighting) {
    app.fighting = false;
    const closed = `connection closed during the fight (code ${code}${reason ? `: ${reason}` : ''})`;
    // keep the server's own explanation, if it sent one just before closing
    showError(ui.error.hidden || !ui.error.textContent ? closed : `${ui.error.textContent} · ${closed}`);
    endXR();
  }
  if (!conn.ended) app.ready = null;
  setStatus(`disconnected (code ${code}${reason ? `, ${reason}` : ''})`, code === 1000 ? '' : 'bad');
  setButtons();
}

// ------------------------------------------------------------------------------ input + loop

const _hm = new THREE.Vector3();
const _hq = new THREE.Quaternion();
const _tip = new THREE.Vector3();

/** Send one `track` if the cap allows (at most TRACK_MAX_HZ per second). */
function maybeTrack(now, s) {
  if (!app.fighting || app.mode !== 'human' || !app.conn || !app.conn.isOpen) return;
  const period = 1000 / TRACK_MAX_HZ;
  if (now - app.lastTrackMs < period - 1.5) return;
  // on a schedule, not "since the last send": a 120 Hz display still sends ~90 a second
  app.lastTrackMs = Math.max(app.lastTrackMs + period, now - period);
  // entering or leaving VR swaps desktop and headset poses: untracked for a moment, not a jump
  const dev = (p) => (p && now >= app.trackPauseUntil ? device(p.pos, p.quat) : null);
  if (app.conn.track(dev(s.head), dev(s.left), dev(s.right), now / 1000)) debug.tracks++;
}

/** The player's own sword from the top hand (cm pose, gfnn convention), no round trip. */
function drawLocalSword(top, others) {
  if (!top) {
    arena.player.updateLocal(null, null, 0, []);
    debug.localSword = null;
    return;
  }
  _hm.copy(top.pos).multiplyScalar(CM);
  arena.player.updateLocal(_hm, top.quat, app.swordCm * CM, others);
  _tip.set(0, 0, app.swordCm).applyQuaternion(top.quat).add(top.pos);
  debug.localSword = { hilt: top.pos.toArray(), tip: _tip.toArray() };
}

function desktopStep(now, dt) {
  const s = desktop.update(dt);
  _hm.copy(s.head.pos).multiplyScalar(CM);
  _hq.copy(s.head.quat).multiply(R_Y180);   // back to a camera's -z look
  arena.setHead(_hm, _hq);
  maybeTrack(now, s);
  return s;
}

function xrStep(now, frame) {
  const s = xrInput.sample(frame);
  maybeTrack(now, s);
  s.top = s[app.hand] || null;
  return s;
}

function handPoses(s) {
  const out = [];
  for (const side of ['left', 'right']) {
    const p = s[side];
    if (!p) continue;
    out.push({ pos: p.pos.clone().multiplyScalar(CM), quat: p.quat.clone() });
  }
  return out;
}

function loop(time, xrFrame) {
  const now = performance.now();
  const dt = app.lastNow === null ? 0 : (now - app.lastNow) / 1000;
  app.lastNow = now;
  const human = app.mode === 'human';
  const presenting = arena.renderer.xr.isPresenting;
  let localHead = null;
  if (human) {
    const s = presenting ? xrStep(now, xrFrame) : desktopStep(now, dt);
    // hand markers: at the controllers in VR, in the orbit view; not in the desktop's own view
    drawLocalSword(s.top, presenting || arena.view === 'orbit' ? handPoses(s) : []);
    if (s.head) localHead = s.head.pos.toArray();
  } else {
    drawLocalSword(null);
  }
  const sample = playback.sample(now);
  if (sample.hasCharacter) arena.character.update(sample.joints);
  const localShown = human && arena.player.local.group.visible;
  // a human's own head is known locally; the echo (null while untracked) is for a bot
  arena.player.updateEcho(localHead || sample.head, sample.hilt, sample.tip, { ghost: localShown });
  arena.flashes.update(now);
  if (app.conn && now - app.lastHudMs > 250) {
    app.lastHudMs = now;
    hud.rates(app.conn.rates());
  }
  arena.render();
}

// ------------------------------------------------------------------------------ controls

function setupOrbitControls() {
  const el = arena.renderer.domElement;
  let drag = null;
  el.addEventListener('contextmenu', (e) => e.preventDefault());
  el.addEventListener('pointerdown', (e) => {
    const rotate = e.button === 2 || (e.button === 0 && (app.mode === 'bot' || e.shiftKey));
    if (!rotate || arena.view !== 'orbit') return;
    drag = { x: e.clientX, y: e.clientY, id: e.pointerId };
    el.setPointerCapture(e.pointerId);
  });
  el.addEventListener('pointermove', (e) => {
    if (!drag || e.pointerId !== drag.id) return;
    arena.orbit.rotate(e.clientX - drag.x, e.clientY - drag.y);
    drag.x = e.clientX;
    drag.y = e.clientY;
  });
  const end = (e) => {
    if (drag && e.pointerId === drag.id) drag = null;
  };
  el.addEventListener('pointerup', end);
  el.addEventListener('pointercancel', end);
  el.addEventListener('wheel', (e) => {
    if (arena.view !== 'orbit') return;
    e.preventDefault();
    arena.orbit.zoom(e.deltaY);
  }, { passive: false });
}

function setupKeys() {
  window.addEventListener('keydown', (e) => {
    const tag = e.target && e.target.tagName;
    if (tag === 'INPUT' || tag === 'SELECT' || tag === 'TEXTAREA' || e.ctrlKey || e.metaKey || e.altKey) return;
    if (e.key === 'v' || e.key === 'V') setView(arena.view === 'first' ? 'orbit' : 'first');
    else if (e.key === 'h' || e.key === 'H') ui.panel.classList.toggle('hidden');
    else if (e.key === 'Escape') summary.hide();
  });
}

async function setupVR() {
  if (!navigator.xr || typeof navigator.xr.isSessionSupported !== 'function') return;
  let ok = false;
  try {
    ok = await navigator.xr.isSessionSupported('immersive-vr');
  } catch (e) {
    ok = false;
  }
  if (!ok) return;
  installFloorSpace(arena.renderer.xr, {
    eyeM: () => desktop.eye.y * CM,   // the form's height x the eye ratio
    onSpace: (fs) => {
      if (fs.fallback) {
        hud.log(`no local-floor space on this device: the floor is assumed ${Math.round(desktop.eye.y)} cm `
          + 'below the head (the height in the form x 0.94)', null, 'ev-info');
      }
    },
    onReset: () => {   // recentred: the poses jump, so the devices go untracked for a moment
      app.trackPauseUntil = performance.now() + 300;
      hud.log('tracking recentred', null, 'ev-info');
    },
    onError: (e) => showError(`could not start VR: ${e && e.message ? e.message : e}`),
  });
  document.body.appendChild(VRButton.createButton(arena.renderer));
  arena.renderer.xr.addEventListener('sessionstart', () => {
    app.trackPauseUntil = performance.now() + 300;
    // in VR a person sees through their own eyes; a watched bot keeps its drawn body
    arena.player.firstPerson = app.mode === 'human';
    ui.view.textContent = 'VR';
    hud.log('VR session started', null, 'ev-info');
  });
  arena.renderer.xr.addEventListener('sessionend', () => {
    app.trackPauseUntil = performance.now() + 300;
    setView(arena.view);
    arena.resize();
    hud.log('VR session ended', null, 'ev-info');
  });
}

function init() {
  ui.form.addEventListener('submit', startFight);
  ui.form.addEventListener('change', syncForm);
  ui.stop.addEventListener('click', stopFight);
  ui.reconnect.addEventListener('click', () => { showError(''); connect(); });
  setupOrbitControls();
  setupKeys();
  syncForm();
  setupVR();
  connect();
  arena.renderer.setAnimationLoop(loop);
}

init();
