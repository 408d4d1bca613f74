// play.js: the browser client of `gfnn locomotion play MODEL.json [MODEL.json ...]`
// (server: src/gfnn/web/play.py; messages: src/gfnn/locomotion/play.py, PlaySession.info/step).
//
// One WebSocket (/ws, protocol.js's Connection) per page: the server sends `ready` (the
// characters' skeletons, lanes and max speeds, the evaluation path) and then one `frame` per
// model frame (24 per second) with every character's joints, root, facing, past and predicted
// future trajectory samples, the controller's current request, the actual speed, the GFNN grid
// coordinate and the rejected-frame counters. The page sends `control` (a world direction, 0 =
// +z, positive towards +x, and a speed in cm/s), `mode`, `reset` and `pause`.
//
// * Scene (scene.js): one CharacterRig per character (radii scaled to its size against the
//   fighter's 175 cm, as viewer.js does), a name label each; on the floor the past samples
//   (grey discs), the predicted future samples (discs in the character's colour), an arrow for
//   the requested direction (length: 0.5 s at the requested speed) and, in path mode, each
//   lane's copy of the evaluation path. Joints are interpolated between the two latest frames
//   at the screen's rate; non-finite joints are hidden, never drawn as NaN.
// * Camera: the orbit camera of scene.js around the characters' centroid (follow), drag turns,
//   wheel zooms, right- or Shift-drag pans (and stops following).
// * Input: WASD / arrow keys give a direction relative to the camera's view (W: away from the
//   camera on the floor), at the walk speed of the slider, Shift runs (the slider's maximum:
//   the smallest max_speed of the characters, at most 300 cm/s), no key stands (speed 0). A
//   gamepad (the Gamepad API, polled every animation frame): the left stick's direction
//   relative to the camera, its magnitude (dead zone 0.15) x the maximum speed, the right
//   trigger runs at the maximum. A control goes out when the request changes and every 100 ms
//   while moving, at most ~30 per second.
// * HUD: one card per character (requested and actual speed, a 10 s plot of both, the grid
//   coordinate on the expert knots with a short trail (hidden without one: a MANN), the
//   counters, a warning while diverged frames arrive, the path error and laps in path mode),
//   the connection state, the frame rate and the server's lag; errors and closes in the page.
//
// window.__gfnnPlay exposes the state for tests and for the console. ?quality=low: no
// antialiasing, no shadows (software GL, tests).

import { CharacterRig, THREE, attachOrbitDrag, makeFloorGrid, plainArena, replaceGrid } from './scene.js';
import { CM, Connection, fin, packPoints, wsUrl } from './protocol.js';

const $ = (id) => document.getElementById(id);

const FIGHTER_SIZE_CM = 175;       // the size the rig's radii are made for
const PALETTE = ['#6fd3ff', '#ffc857', '#b392f0', '#7ee787', '#ff8b94', '#f0a35e', '#9aa8ff', '#5fe0c9'];
const PAST_COLOUR = 0x8d97a5;
const ARROW_COLOUR = 0xf4f7fb;     // white: apart from every character's colour
const REQUEST_PLOT = '#f4f7fb';
const SPEED_CAP = 300;             // cm/s: the slider's (and the run's) top
const WALK_DEFAULT = 150;          // cm/s
const DEAD_ZONE = 0.15;            // gamepad sticks
const RESEND_MS = 100;             // a moving request is repeated this often
const MIN_SEND_MS = 34;            // at most ~30 control messages per second
const PLOT_S = 10;                 // the speed plot's window (s)
const GAMMA_TRAIL = 36;            // grid-coordinate trail (frames, 1.5 s at 24 fps)
const ARROW_S = 0.5;               // the request arrow is the distance of 0.5 s at the speed
const DIVERGED_HOLD_MS = 700;      // the warning stays this long after a diverged frame
const HUD_MS = 100;                // the cards are redrawn at most this often
const JUMP_CM = 150;               // a root moving farther in one frame is not interpolated
const GRID_M = 60;                 // floor grid (1 m squares), moved with the camera's target
const MOVE = {
  KeyW: [0, 1], ArrowUp: [0, 1], KeyS: [0, -1], ArrowDown: [0, -1],
  KeyA: [-1, 0], ArrowLeft: [-1, 0], KeyD: [1, 0], ArrowRight: [1, 0],
};
const CLOSE_MEANING = {
  1000: 'closed normally',
  1001: 'the server went away (stopped or restarted)',
  1006: 'the connection was lost: is gfnn locomotion play still running?',
  1008: 'too many malformed messages (policy violation)',
  1009: 'a message was too big for the server (at most 1 KiB)',
  1011: 'internal error on the server: see its log',
  1013: 'the server is busy: all its sessions are taken (try again later, or start it with a larger --max-sessions)',
};

const ui = {
  panel: $('ppanel'), status: $('conn-status'), detail: $('conn-detail'), stick: $('btn-stick'),
  path: $('btn-path'), reset: $('btn-reset'), pause: $('btn-pause'), reconnect: $('btn-reconnect'),
  walk: $('walk'), walkText: $('walk-readout'), follow: $('opt-follow'), request: $('request-readout'),
  error: $('error'), cards: $('cards'), labels: $('labels'), banner: $('banner'),
};

// ?quality=low: no antialiasing and no shadows (software GL, slow machines, tests)
const arena = plainArena($('viewport'), { minRadius: 0.4, maxRadius: 150 });

const state = {
  conn: null,
  info: null,            // the ready message
  modes: ['stick', 'path'],
  mode: 'stick',         // the mode this page asked for
  paused: false,
  frame: null,           // the latest frame message (as received)
  frames: 0,             // frames received on this connection
  prev: null,            // packed frames: the one before the latest, the latest
  latest: null,
  latestAt: 0,           // performance.now() at the latest frame
  interval: 1000 / 24,   // measured time between frames (ms)
  walk: WALK_DEFAULT,
  runSpeed: SPEED_CAP,
  request: { direction: 0, speed: 0, source: 'none' },
  lastDirection: 0,
  lastControl: null,     // the last control message sent
  lastSentAt: -1e9,
  forceSend: true,       // send the request again (a new session, a reset or mode change)
  sent: 0,               // messages sent on this page (all types)
  controls: 0,           // control messages sent
  errors: [],            // server error messages
  closes: [],            // {code, reason, meaning}
  restarts: [],          // the first frame after each (re)start: {i, mode, roots}
  gamepad: null,         // the id of the gamepad in use
  camInit: false,
  camOffset: [0, 0],     // camera target - the characters' centroid (m), decaying
  lastCentroid: null,
  following: false,
  targetY: 0.3,
  lastNow: null,
  lastHud: 0,
  arrivals: [],          // performance.now() of the frames of the last 3 s
  connectedAt: 0,
};

const chars = [];         // PlayChar, in the server's order
const keys = new Set();   // held key codes

// ------------------------------------------------------------------------------ helpers

const int0 = (v) => (Number.isFinite(v) ? Math.round(v) : 0);
const ok2 = (p) => Number.isFinite(p[0]) && Number.isFinite(p[1]);
const wrap = (a) => Math.atan2(Math.sin(a), Math.cos(a));
const clamp = THREE.MathUtils.clamp;

/** [x, z] of finite numbers or [NaN, NaN]. */
function xz(p) {
  return Array.isArray(p) ? [fin(p[0]), fin(p[1])] : [NaN, NaN];
}

/** A list of [x, z] points: the finite ones. */
function points(rows) {
  if (!Array.isArray(rows)) return [];
  return rows.map(xz).filter(ok2);
}

/** A frame message -> per character the numbers the page draws (validated, NaN where missing). */
function packFrame(msg) {
  const list = Array.isArray(msg.characters) ? msg.characters : [];
  return {
    i: Number.isFinite(msg.i) ? msg.i : NaN,
    mode: typeof msg.mode === 'string' ? msg.mode : '',
    lag: fin(msg.lag_s),
    chars: chars.map((c, k) => {
      const d = list[k] && typeof list[k] === 'object' ? list[k] : {};
      const g = Array.isArray(d.gamma) ? [fin(d.gamma[0]), fin(d.gamma[1])] : null;
      const req = Array.isArray(d.requested) ? [fin(d.requested[0]), fin(d.requested[1])] : [NaN, NaN];
      return {
        root: xz(d.root), yaw: fin(d.yaw), joints: packPoints(d.joints, c.J),
        past: points(d.past), future: points(d.future), requested: req, speed: fin(d.speed),
        gamma: g && ok2(g) ? g : null, diverged: d.diverged === true,
        rejected: int0(d.rejected), recoveries: int0(d.recoveries),
        ignored: int0(d.control_ignored), clamped: int0(d.control_clamped),
        pathError: fin(d.path_error), laps: fin(d.laps),
        warnings: Array.isArray(d.warnings)
          ? d.warnings.filter((w) => typeof w === 'string').slice(0, 4).map((w) => w.slice(0, 200)) : [],
      };
    }),
  };
}

/** Interpolate joint j of a and b (packed) into out; one side missing: the nearest decides. */
function lerpJoint(a, b, j, u, out) {
  const o = 3 * j;
  const aok = !Number.isNaN(a[o]), bok = !Number.isNaN(b[o]);
  if (aok && bok) {
    out[o] = a[o] + (b[o] - a[o]) * u;
    out[o + 1] = a[o + 1] + (b[o + 1] - a[o + 1]) * u;
    out[o + 2] = a[o + 2] + (b[o + 2] - a[o + 2]) * u;
    return;
  }
  const s = u < 0.5 ? (aok ? a : null) : (bok ? b : null);
  if (!s) {
    out[o] = out[o + 1] = out[o + 2] = NaN;
    return;
  }
  out[o] = s[o]; out[o + 1] = s[o + 1]; out[o + 2] = s[o + 2];
}

function fmt(v, digits = 0) {
  return Number.isFinite(v) ? v.toFixed(digits) : '–';
}

function el(tag, cls, text) {
  const e = document.createElement(tag);
  if (cls) e.className = cls;
  if (text !== undefined) e.textContent = text;
  return e;
}

// ------------------------------------------------------------------------------ floor objects

const DISC = new THREE.CircleGeometry(1, 18).rotateX(-Math.PI / 2);
// the arrow: a shaft along +z from 0 to 1 and a head with its base at 0 and its tip at z = 1
const SHAFT = new THREE.PlaneGeometry(1, 1).rotateX(-Math.PI / 2).translate(0, 0, 0.5);
const HEAD = new THREE.BufferGeometry();
HEAD.setAttribute('position', new THREE.Float32BufferAttribute([-0.5, 0, 0, 0.5, 0, 0, 0, 0, 1], 3));

function flatMaterial(colour, opacity) {
  return new THREE.MeshBasicMaterial({ color: colour, transparent: true, opacity, depthWrite: false,
    side: THREE.DoubleSide });
}

/** A line of up to n points (metres) on the floor, updated in place. */
function makeLine(colour, n, opacity) {
  const geo = new THREE.BufferGeometry();
  geo.setAttribute('position', new THREE.BufferAttribute(new Float32Array(3 * n), 3));
  geo.setDrawRange(0, 0);
  const line = new THREE.Line(geo, new THREE.LineBasicMaterial({ color: colour, transparent: true, opacity }));
  line.frustumCulled = false;
  return line;
}

/** A flat ribbon `widthM` wide along the closed polyline pts ([x, z] cm), at height y (m). */
function makeRibbon(pts, widthM, y, material) {
  const n = pts.length;
  const pos = new Float32Array(n * 2 * 3);
  const idx = [];
  for (let k = 0; k < n; k++) {
    const a = pts[(k - 1 + n) % n], b = pts[(k + 1) % n];
    let tx = b[0] - a[0], tz = b[1] - a[1];
    const len = Math.hypot(tx, tz) || 1;
    tx /= len; tz /= len;
    const nx = -tz * widthM / 2, nz = tx * widthM / 2;
    const x = pts[k][0] * CM, z = pts[k][1] * CM;
    pos.set([x + nx, y, z + nz, x - nx, y, z - nz], 6 * k);
    const k1 = (k + 1) % n;
    idx.push(2 * k, 2 * k + 1, 2 * k1, 2 * k + 1, 2 * k1 + 1, 2 * k1);
  }
  const geo = new THREE.BufferGeometry();
  geo.setAttribute('position', new THREE.BufferAttribute(pos, 3));
  geo.setIndex(idx);
  return new THREE.Mesh(geo, material);
}

// the arena's 20 m grid would end under the characters once they walk away: a larger one
// that moves by whole metres with the camera's target, and a floor that follows
replaceGrid(arena, makeFloorGrid(GRID_M, 0, 0, { axis: false }));
if (arena.floor) arena.floor.scale.setScalar(5);   // 200 m

// ------------------------------------------------------------------------------ characters

const _a = new THREE.Vector3();
const _b = new THREE.Vector3();
const _c = new THREE.Vector3();
const _box = new THREE.Box3();

class PlayChar {
  constructor(info, index, pathPts) {
    const d = info && typeof info === 'object' ? info : {};
    this.index = index;
    this.name = String(d.name ?? `character ${index}`);
    this.kind = String(d.kind ?? '');
    this.colour = PALETTE[index % PALETTE.length];
    const names = Array.isArray(d.names) ? d.names.map(String) : [];
    const parents = Array.isArray(d.parents) ? d.parents : [];
    const J = Math.min(names.length, parents.length);
    this.J = J;
    this.names = names.slice(0, J);
    this.parents = parents.slice(0, J).map((p) => (Number.isInteger(p) && p >= 0 && p < J ? p : -1));
    const off = xz(d.offset);
    this.offset = ok2(off) ? off : [0, 0];
    const g = Array.isArray(d.grid) ? d.grid.slice(0, 2) : null;
    this.grid = g && g.length === 2 && g.every((n) => Number.isInteger(n) && n >= 1) ? g : null;
    this.maxSpeed = Number.isFinite(d.max_speed) && d.max_speed > 0 ? d.max_speed : SPEED_CAP;
    this.buf = new Float32Array(J * 3).fill(NaN);
    this.built = false;
    this.radiusScale = 1;
    this.heightCm = 60;
    this.rootNow = [NaN, NaN];
    this.divergedAt = -1e9;
    this.lastWarning = '';      // the controller's latest warning, as the server sent it
    this.divergedFrames = 0;
    this.plotN = Math.round(PLOT_S * 24);
    this.histReq = [];
    this.histAct = [];
    this.trail = [];
    this.last = null;              // the latest packed record

    // scene: the rig, the floor samples, the arrow, the lane's path
    this.group = new THREE.Group();
    this.group.name = `character ${index}`;
    arena.scene.add(this.group);
    this.rig = new CharacterRig(arena.scene);
    this.group.add(this.rig.group);
    const col = new THREE.Color(this.colour);
    this.pastMat = flatMaterial(PAST_COLOUR, 0.85);
    this.futMat = flatMaterial(col, 0.9);
    this.pastDiscs = [];
    this.futDiscs = [];
    this.pastLine = makeLine(PAST_COLOUR, 32, 0.7);
    this.futLine = makeLine(col, 32, 0.8);
    this.group.add(this.pastLine, this.futLine);
    this.arrow = new THREE.Group();
    this.arrow.name = 'request';
    const am = flatMaterial(ARROW_COLOUR, 0.85);
    this.shaft = new THREE.Mesh(SHAFT, am);
    this.head = new THREE.Mesh(HEAD, am);
    this.arrow.add(this.shaft, this.head);
    this.arrow.visible = false;
    this.group.add(this.arrow);
    this.path = null;
    if (pathPts.length >= 3) {
      const lane = pathPts.map((p) => [p[0] + this.offset[0], p[1] + this.offset[1]]);
      this.path = makeRibbon(lane, 0.05, 0.003, flatMaterial(col, 0.45));
      this.path.name = 'path';
      this.path.visible = false;
      this.group.add(this.path);
    }

    // page: the label over the character, the card
    this.label = el('div', 'play-label');
    this.label.style.setProperty('--c', this.colour);
    this.label.append(this.name, ' ', el('small', '', this.kind));
    this.label.style.display = 'none';
    ui.labels.appendChild(this.label);
    this.buildCard();
  }

  buildCard() {
    const card = el('div', 'card');
    card.style.setProperty('--c', this.colour);
    card.dataset.index = String(this.index);
    const head = el('div', 'card-head');
    const sw = el('span', 'sw');
    sw.style.background = this.colour;
    sw.style.margin = '0';
    head.append(sw, el('span', 'name', this.name), el('span', 'kind', this.kind));
    head.title = `${this.name} (${this.kind})`;
    const warn = el('div', 'warn', '⚠ diverged: frames rejected, the last good pose is held');
    const body = el('div', 'card-body');
    const nums = el('div', 'nums');
    const row = (k) => {
      const r = el('div');
      const v = el('b');
      r.append(el('span', 'k', k), v);
      nums.appendChild(r);
      return { row: r, v };
    };
    this.ui = { card, warn };
    this.ui.req = row('request').v;
    this.ui.act = row('actual').v;
    const pe = row('path err');
    pe.row.classList.add('path-only');
    this.ui.pathErr = pe.v;
    const laps = row('laps');
    laps.row.classList.add('path-only');
    this.ui.laps = laps.v;
    this.ui.counts = el('div', 'counts');
    nums.appendChild(this.ui.counts);
    this.ui.note = el('div', 'note');
    nums.appendChild(this.ui.note);
    const gamma = el('div', 'gamma');
    this.ui.gammaCanvas = el('canvas', 'gamma-plot');
    this.ui.gammaCanvas.width = this.ui.gammaCanvas.height = 72;
    gamma.append(this.ui.gammaCanvas, el('small', '', 'γ: speed →, direction ↑'));
    gamma.title = this.grid ? `the grid coordinate on the ${this.grid.join('x')} expert knots` : '';
    gamma.hidden = true;
    this.ui.gamma = gamma;
    this.ui.speedCanvas = el('canvas', 'speed-plot');
    this.ui.speedCanvas.width = 270;
    this.ui.speedCanvas.height = 54;
    const legend = el('div', 'legend');
    const li = (c, t) => {
      const i = el('i');
      i.style.background = c;
      legend.append(i, t, ' ');
    };
    li(REQUEST_PLOT, 'requested');
    li(this.colour, 'actual speed (cm/s, last 10 s)');
    body.append(nums, gamma, this.ui.speedCanvas, legend);
    card.append(head, warn, body);
    ui.cards.appendChild(card);
  }

  dispose() {
    arena.scene.remove(this.group);
    this.group.traverse((o) => {
      if (o.geometry && ![DISC, SHAFT, HEAD].includes(o.geometry)) o.geometry.dispose();
      if (o.material) o.material.dispose();
    });
    this.label.remove();
    this.ui.card.remove();
  }

  /** Build the rig on the first finite pose: its radii scaled to its size. */
  build(joints) {
    _box.makeEmpty();
    for (let j = 0; j < this.J; j++) {
      if (!Number.isNaN(joints[3 * j])) _box.expandByPoint(_a.set(joints[3 * j], joints[3 * j + 1], joints[3 * j + 2]));
    }
    if (_box.isEmpty()) return;
    const s = _box.getSize(_a);
    const ext = Math.max(s.x, s.y, s.z);
    this.radiusScale = ext > 0 ? clamp(ext / FIGHTER_SIZE_CM, 0.08, 4) : 1;
    this.heightCm = Math.max(10, _box.max.y);
    this.rig.build({ names: this.names, parents: this.parents }, { radiusScale: this.radiusScale });
    this.group.add(this.rig.group);
    this.built = true;
  }

  /** A new frame's record r (packed): the HUD's history. */
  push(r, now) {
    this.last = r;
    this.histReq.push(r.requested[1]);
    this.histAct.push(r.speed);
    if (this.histReq.length > this.plotN) {
      this.histReq.shift();
      this.histAct.shift();
    }
    if (r.gamma) {
      this.trail.push(r.gamma);
      if (this.trail.length > GAMMA_TRAIL) this.trail.shift();
    }
    if (r.diverged) {
      this.divergedAt = now;
      this.divergedFrames++;
    }
    if (r.warnings.length) this.lastWarning = r.warnings[r.warnings.length - 1];
    else if (!(r.rejected || r.recoveries || r.ignored || r.clamped)) this.lastWarning = '';   // after a reset
    if (!this.built) this.build(r.joints);
  }

  /** Pose and floor objects between records a and b at u in [0, 1]. */
  update(a, b, u, mode) {
    let w = u;
    const ja = Math.hypot(b.root[0] - a.root[0], b.root[1] - a.root[1]);
    if (!(ja < JUMP_CM)) w = 1;          // a reset or a recovery: no sweep across the floor
    for (let j = 0; j < this.J; j++) lerpJoint(a.joints, b.joints, j, w, this.buf);
    if (this.built) this.rig.update(this.buf);
    let rx = NaN, rz = NaN;
    if (ok2(a.root) && ok2(b.root)) {
      rx = a.root[0] + (b.root[0] - a.root[0]) * w;
      rz = a.root[1] + (b.root[1] - a.root[1]) * w;
    } else if (ok2(b.root)) {
      [rx, rz] = b.root;
    }
    this.rootNow = [rx, rz];
    // the trajectory samples glide with the interpolated root
    const dx = Number.isFinite(rx) && ok2(b.root) ? rx - b.root[0] : 0;
    const dz = Number.isFinite(rz) && ok2(b.root) ? rz - b.root[1] : 0;
    this.samples(b.past, this.pastDiscs, this.pastMat, this.pastLine, 3.2, dx, dz);
    this.samples(b.future, this.futDiscs, this.futMat, this.futLine, 4.2, dx, dz);
    const [dir, sp] = b.requested;
    const show = Number.isFinite(rx) && Number.isFinite(rz) && Number.isFinite(dir) && sp > 1;
    this.arrow.visible = show;
    if (show) {
      const len = sp * ARROW_S * CM;
      const hl = Math.min(0.14, 0.45 * len), hw = Math.max(0.05, 0.6 * hl);
      this.arrow.position.set(rx * CM, 0.006, rz * CM);
      this.arrow.rotation.set(0, dir, 0);
      this.shaft.scale.set(0.035, 1, Math.max(1e-3, len - hl));
      this.head.position.set(0, 0, len - hl);
      this.head.scale.set(hw * 2, 1, hl);
    }
    if (this.path) this.path.visible = mode === 'path';
  }

  samples(pts, pool, mat, line, radiusCm, dx, dz) {
    while (pool.length < pts.length) {
      const m = new THREE.Mesh(DISC, mat);
      m.scale.setScalar(radiusCm * CM);
      this.group.add(m);
      pool.push(m);
    }
    const arr = line.geometry.attributes.position;
    const n = Math.min(pts.length, arr.count);
    for (let k = 0; k < pool.length; k++) {
      const m = pool[k];
      m.visible = k < pts.length;
      if (!m.visible) continue;
      const x = (pts[k][0] + dx) * CM, z = (pts[k][1] + dz) * CM;
      m.position.set(x, 0.005 + 0.0002 * k, z);
      if (k < n) arr.setXYZ(k, x, 0.004, z);
    }
    arr.needsUpdate = true;
    line.geometry.setDrawRange(0, n >= 2 ? n : 0);
  }

  /** The current pose's box (world, metres); empty when nothing is finite. */
  poseBox(box) {
    box.makeEmpty();
    for (let j = 0; j < this.J; j++) {
      if (Number.isNaN(this.buf[3 * j])) continue;
      box.expandByPoint(_a.set(this.buf[3 * j] * CM, this.buf[3 * j + 1] * CM, this.buf[3 * j + 2] * CM));
    }
    return box;
  }

  placeLabel(camera, w, h, now) {
    const box = this.poseBox(_box);
    if (box.isEmpty() || !this.built) {
      this.label.style.display = 'none';
      return;
    }
    if (ok2(this.rootNow)) _c.set(this.rootNow[0] * CM, 0, this.rootNow[1] * CM);
    else box.getCenter(_c);
    _c.y = box.max.y + 0.12 * Math.max(0.5, this.radiusScale);
    _c.project(camera);
    if (_c.z > 1 || _c.z < -1 || Math.abs(_c.x) > 1.2 || Math.abs(_c.y) > 1.2) {
      this.label.style.display = 'none';
      return;
    }
    this.label.style.display = '';
    this.label.classList.toggle('diverged', now - this.divergedAt < DIVERGED_HOLD_MS);
    const x = (_c.x * 0.5 + 0.5) * w, y = (-_c.y * 0.5 + 0.5) * h;
    this.label.style.transform = `translate(${x.toFixed(1)}px, ${y.toFixed(1)}px) translate(-50%, -100%)`;
  }

  get gammaShown() {
    return !!(this.grid && this.last && this.last.gamma);
  }

  /** The card: numbers, counters, warning, plots. */
  hud(now, mode, ymaxHint) {
    const r = this.last;
    if (!r) return;
    const u = this.ui;
    u.req.textContent = Number.isFinite(r.requested[1])
      ? `${fmt(r.requested[1])} cm/s @ ${fmt(THREE.MathUtils.radToDeg(r.requested[0]))}°` : '–';
    u.act.textContent = `${fmt(r.speed)} cm/s`;
    u.card.classList.toggle('path', mode === 'path' && Number.isFinite(r.pathError));
    u.pathErr.textContent = `${fmt(r.pathError, 1)} cm`;
    u.laps.textContent = fmt(r.laps, 2);
    let counts = `rejected ${r.rejected} · recoveries ${r.recoveries}`;
    if (r.ignored || r.clamped) counts += ` · control ignored ${r.ignored}, clamped ${r.clamped}`;
    u.counts.textContent = counts;
    u.counts.classList.toggle('bad', r.rejected > 0 || r.recoveries > 0);
    u.note.textContent = this.lastWarning;
    u.note.title = this.lastWarning;
    u.card.classList.toggle('diverged', now - this.divergedAt < DIVERGED_HOLD_MS);
    u.gamma.hidden = !this.gammaShown;
    if (this.gammaShown) this.drawGamma();
    this.drawSpeed(ymaxHint);
  }

  drawSpeed(ymaxHint) {
    const cv = this.ui.speedCanvas, g = cv.getContext('2d');
    const w = cv.width, h = cv.height;
    let top = ymaxHint;
    for (const v of this.histAct) if (v > top) top = v;
    for (const v of this.histReq) if (v > top) top = v;
    top = Math.max(100, Math.ceil(top / 100) * 100);
    g.clearRect(0, 0, w, h);
    g.fillStyle = 'rgba(0, 0, 0, 0.25)';
    g.fillRect(0, 0, w, h);
    g.strokeStyle = '#2c333d';
    g.lineWidth = 1;
    for (let v = 100; v < top; v += 100) {
      const y = Math.round(h - 2 - (v / top) * (h - 4)) + 0.5;
      g.beginPath();
      g.moveTo(0, y);
      g.lineTo(w, y);
      g.stroke();
    }
    const line = (vals, colour, width) => {
      g.strokeStyle = colour;
      g.lineWidth = width;
      g.beginPath();
      let pen = false;
      const n = vals.length;
      for (let k = 0; k < n; k++) {
        const v = vals[k];
        if (!Number.isFinite(v)) {
          pen = false;
          continue;
        }
        const x = w - (n - 1 - k) * (w / (this.plotN - 1));
        const y = h - 2 - (clamp(v, 0, top) / top) * (h - 4);
        if (pen) g.lineTo(x, y);
        else g.moveTo(x, y);
        pen = true;
      }
      g.stroke();
    };
    g.setLineDash([4, 3]);
    line(this.histReq, REQUEST_PLOT, 1.2);
    g.setLineDash([]);
    line(this.histAct, this.colour, 1.6);
    g.fillStyle = '#8f9aa8';
    g.font = '10px system-ui, sans-serif';
    g.fillText(`${top}`, 3, 10);
  }

  drawGamma() {
    const cv = this.ui.gammaCanvas, g = cv.getContext('2d');
    const s = cv.width, pad = 7, inner = s - 2 * pad;
    const X = (v) => pad + clamp(v, -0.1, 1.1) * inner, Y = (v) => pad + (1 - clamp(v, -0.1, 1.1)) * inner;
    g.clearRect(0, 0, s, s);
    g.fillStyle = 'rgba(0, 0, 0, 0.25)';
    g.fillRect(0, 0, s, s);
    const [n0, n1] = this.grid;
    const knot = (i, n) => (n > 1 ? i / (n - 1) : 0.5);
    g.strokeStyle = '#38414d';
    g.lineWidth = 1;
    g.strokeRect(pad + 0.5, pad + 0.5, inner, inner);
    for (let i = 0; i < n0; i++) {
      g.beginPath();
      g.moveTo(X(knot(i, n0)), Y(0));
      g.lineTo(X(knot(i, n0)), Y(1));
      g.stroke();
    }
    for (let j = 0; j < n1; j++) {
      g.beginPath();
      g.moveTo(X(0), Y(knot(j, n1)));
      g.lineTo(X(1), Y(knot(j, n1)));
      g.stroke();
    }
    g.fillStyle = '#8f9aa8';
    for (let i = 0; i < n0; i++) {
      for (let j = 0; j < n1; j++) g.fillRect(X(knot(i, n0)) - 2, Y(knot(j, n1)) - 2, 4, 4);
    }
    const t = this.trail;
    g.strokeStyle = this.colour;
    for (let k = 1; k < t.length; k++) {
      g.globalAlpha = 0.15 + 0.6 * (k / t.length);
      g.beginPath();
      g.moveTo(X(t[k - 1][0]), Y(t[k - 1][1]));
      g.lineTo(X(t[k][0]), Y(t[k][1]));
      g.stroke();
    }
    g.globalAlpha = 1;
    const p = this.last.gamma;
    g.fillStyle = this.colour;
    g.strokeStyle = '#ffffff';
    g.beginPath();
    g.arc(X(p[0]), Y(p[1]), 3.5, 0, 2 * Math.PI);
    g.fill();
    g.stroke();
  }

  info() {
    return {
      index: this.index, name: this.name, kind: this.kind, colour: this.colour, built: this.built,
      joints: this.J, offset: this.offset, grid: this.grid, maxSpeed: this.maxSpeed,
      radiusScale: this.radiusScale, root: this.rootNow.slice(), gammaShown: this.gammaShown,
      gammaVisible: !this.ui.gamma.hidden, pathVisible: !!(this.path && this.path.visible),
      arrowVisible: this.arrow.visible, label: this.label.textContent,
      labelShown: this.label.style.display !== 'none', divergedFrames: this.divergedFrames,
      diverged: this.ui.card.classList.contains('diverged'),
    };
  }
}

// ------------------------------------------------------------------------------ page

function showError(text) {
  const last = ui.error.lastElementChild;
  if (last && last.dataset.text === text) {         // repeated: count it
    const n = Number(last.dataset.n || 1) + 1;
    last.dataset.n = String(n);
    last.textContent = `${text} (×${n})`;
  } else {
    const line = el('div', 'line', text);
    line.dataset.text = text;
    ui.error.appendChild(line);
    while (ui.error.childElementCount > 8) ui.error.firstElementChild.remove();
  }
  ui.error.hidden = false;
}

function clearErrors() {
  ui.error.textContent = '';
  ui.error.hidden = true;
}

function setStatus(text, cls = '') {
  ui.status.textContent = text;
  ui.status.className = `status ${cls}`;
}

function setBanner(text) {
  ui.banner.hidden = !text;
  ui.banner.textContent = text || '';
}

function syncButtons() {
  const open = !!(state.conn && state.conn.isOpen && state.info);
  ui.stick.classList.toggle('active', state.mode === 'stick');
  ui.path.classList.toggle('active', state.mode === 'path');
  ui.pause.classList.toggle('on', state.paused);
  ui.pause.textContent = state.paused ? 'Resume' : 'Pause';
  for (const b of [ui.stick, ui.path, ui.reset, ui.pause]) b.disabled = !open;
  ui.path.disabled = !open || !state.modes.includes('path');
  ui.reconnect.hidden = !state.conn || ['open', 'connecting'].includes(state.conn.state);
  const closed = state.conn && state.conn.state === 'closed';
  setBanner(closed ? 'disconnected: Reconnect opens a new session' : (state.paused ? 'paused (Space resumes)' : ''));
}

function setWalk(v) {
  const s = Number(v);
  state.walk = clamp(Number.isFinite(s) ? s : WALK_DEFAULT, 0, state.runSpeed);
  ui.walk.value = String(state.walk);
  ui.walkText.textContent = `${Math.round(state.walk)} cm/s`;
}

// ------------------------------------------------------------------------------ connection

function connect() {
  if (state.conn) {
    const old = state.conn;
    state.conn = null;
    old.close();
  }
  const conn = new Connection(wsUrl(), {
    onOpen: () => {
      if (conn !== state.conn) return;
      setStatus('connected: waiting for the session …', 'ok');
      syncButtons();
    },
    onClose: (code, reason) => onClose(conn, code, reason),
    onReady: (msg) => onReady(conn, msg),
    onFrame: (msg, now) => onFrame(conn, msg, now),
    onError: (msg) => onServerError(conn, msg),
  });
  state.conn = conn;
  state.frames = 0;
  state.arrivals.length = 0;
  state.connectedAt = performance.now();
  state.paused = false;
  setStatus(`connecting to ${conn.url} …`);
  syncButtons();
  conn.open().catch(() => null);   // a failure to open arrives as a close
}

function onReady(conn, msg) {
  if (conn !== state.conn) return;
  for (const c of chars) c.dispose();
  chars.length = 0;
  state.info = msg;
  state.modes = Array.isArray(msg.modes) && msg.modes.length ? msg.modes.map(String) : ['stick', 'path'];
  state.mode = state.modes.includes(msg.mode) ? msg.mode : 'stick';
  state.paused = false;
  state.prev = state.latest = state.frame = null;
  state.restarts.length = 0;
  state.lastControl = null;
  state.forceSend = true;
  state.camInit = false;
  if (Number.isFinite(msg.fps) && msg.fps > 0) state.interval = 1000 / msg.fps;
  const path = points(msg.path);
  (Array.isArray(msg.characters) ? msg.characters : []).forEach((c, k) => chars.push(new PlayChar(c, k, path)));
  const plotN = Math.round(PLOT_S * (Number.isFinite(msg.fps) && msg.fps > 0 ? msg.fps : 24));
  for (const c of chars) c.plotN = plotN;
  const minMax = chars.reduce((m, c) => Math.min(m, c.maxSpeed), Infinity);
  state.runSpeed = Math.max(10, Math.min(SPEED_CAP, Number.isFinite(minMax) ? minMax : SPEED_CAP));
  ui.walk.max = String(state.runSpeed);
  setWalk(state.walk);
  if (!chars.length) showError('the server sent no characters');
  const protocol = msg.protocol === 1 ? '' : ` (protocol ${msg.protocol}: this page speaks 1)`;
  setStatus(`playing ${chars.length} character(s) at ${fmt(msg.fps, 0)} fps${protocol}`, protocol ? 'bad' : 'ok');
  syncButtons();
}

function onFrame(conn, msg, now) {
  if (conn !== state.conn || !state.info) return;
  const f = packFrame(msg);
  const last = state.latest;
  const restart = !last || !(f.i > last.i) || f.mode !== last.mode;
  if (restart) {
    state.prev = f;
    state.restarts.push({ i: f.i, mode: f.mode, roots: f.chars.map((c) => c.root.slice()) });
    if (state.restarts.length > 20) state.restarts.shift();
    for (const c of chars) c.trail.length = 0;
  } else {
    state.prev = last;
    const dt = now - state.latestAt;
    if (dt > 0) state.interval = clamp(0.85 * state.interval + 0.15 * dt, 15, 500);
  }
  state.latest = f;
  state.latestAt = now;
  state.frame = msg;
  state.frames++;
  state.arrivals.push(now);
  if (state.arrivals.length > 400) state.arrivals.shift();
  f.chars.forEach((r, k) => chars[k].push(r, now));
}

function onServerError(conn, msg) {
  if (conn !== state.conn) return;
  const text = typeof msg.message === 'string' ? msg.message : JSON.stringify(msg).slice(0, 300);
  state.errors.push(text);
  if (state.errors.length > 50) state.errors.shift();
  showError(`server: ${text}`);
}

function onClose(conn, code, reason) {
  if (conn !== state.conn) return;
  const meaning = CLOSE_MEANING[code] || 'closed';
  state.closes.push({ code, reason, meaning });
  showError(`connection closed (code ${code}: ${meaning}${reason ? `; the server said "${reason}"` : ''})`);
  setStatus(`disconnected (code ${code})`, 'bad');
  keys.clear();
  syncButtons();
}

// ------------------------------------------------------------------------------ requests

/** Send one message; false when the socket is not open (nothing is queued). */
function send(msg) {
  if (!state.conn || !state.conn.isOpen || !state.info) return false;
  state.conn.send(msg);
  state.sent++;
  return true;
}

function setMode(m) {
  if (!state.modes.includes(m) || !send({ type: 'mode', mode: m })) return;
  state.mode = m;
  state.forceSend = true;          // the server starts again with a standing request
  syncButtons();
}

function reset() {
  if (!send({ type: 'reset' })) return;
  state.forceSend = true;
}

function setPaused(p) {
  if (!send({ type: 'pause', paused: !!p })) return;
  state.paused = !!p;
  syncButtons();
}

/** The camera's forward direction on the floor [x, z] (unit): W walks this way. */
function viewForward() {
  const az = arena.orbit.azimuth;
  return [-Math.sin(az), -Math.cos(az)];
}

const prevButtons = [false, false, false];

/** The first connected gamepad's reading (null without one); its buttons act on their edges. */
function pollGamepad(dt) {
  let pads = [];
  try {
    pads = navigator.getGamepads ? navigator.getGamepads() : [];
  } catch (e) { /* not allowed here (permissions policy) */ }
  let gp = null;
  for (const p of pads || []) {
    if (p && p.connected !== false) {
      gp = p;
      break;
    }
  }
  state.gamepad = gp ? String(gp.id) : null;
  if (!gp) return null;
  const ax = (i) => (gp.axes && Number.isFinite(gp.axes[i]) ? gp.axes[i] : 0);
  const btn = (i) => {
    const b = gp.buttons && gp.buttons[i];
    if (!b) return 0;
    if (typeof b === 'object') return Number.isFinite(b.value) && b.value > 0 ? b.value : (b.pressed ? 1 : 0);
    return Number(b) || 0;
  };
  const edges = [9, 8, 3].map((i) => btn(i) > 0.5);        // Start, Back, Y
  if (edges[0] && !prevButtons[0]) setPaused(!state.paused);
  if (edges[1] && !prevButtons[1]) reset();
  if (edges[2] && !prevButtons[2]) setMode(state.mode === 'path' ? 'stick' : 'path');
  edges.forEach((v, i) => { prevButtons[i] = v; });
  const rx = ax(2), ry = ax(3);                             // the right stick turns the camera
  if (Math.hypot(rx, ry) > DEAD_ZONE) arena.orbit.rotate(rx * 500 * dt, ry * 350 * dt);
  const lx = ax(0), ly = ax(1), m = Math.hypot(lx, ly);
  const mag = m < DEAD_ZONE ? 0 : Math.min(1, (m - DEAD_ZONE) / (1 - DEAD_ZONE));
  return { x: mag > 0 ? lx / m : 0, y: mag > 0 ? -ly / m : 0, mag, run: btn(7) > 0.5 };
}

/** This animation frame's request: gamepad stick when tilted, else the keys. */
function computeRequest(gp) {
  let kx = 0, ky = 0, speed = 0, source = 'none';
  if (gp && gp.mag > 0) {
    kx = gp.x;
    ky = gp.y;
    speed = gp.run ? state.runSpeed : gp.mag * state.runSpeed;
    source = 'gamepad';
  } else {
    for (const k of keys) {
      const v = MOVE[k];
      if (v) {
        kx += v[0];
        ky += v[1];
      }
    }
    kx = Math.sign(kx);
    ky = Math.sign(ky);
    if (kx || ky) {
      const run = keys.has('ShiftLeft') || keys.has('ShiftRight');
      speed = run ? state.runSpeed : state.walk;
      source = 'keys';
    }
  }
  let direction = state.lastDirection;
  if (kx || ky) {
    const [fx, fz] = viewForward();
    // right on the floor = (-fz, fx) for a y-up camera
    const wx = ky * fx - kx * fz, wz = ky * fz + kx * fx;
    direction = Math.atan2(wx, wz);
    state.lastDirection = direction;
  }
  return { direction, speed, source };
}

/** A control when the request changed, or every 100 ms while moving; at most ~30 per second. */
function maybeSend(now) {
  if (state.mode !== 'stick' || !state.conn || !state.conn.isOpen || !state.info) return;
  const r = state.request, last = state.lastControl;
  const changed = state.forceSend || !last || Math.abs(r.speed - last.speed) > 0.5
    || (r.speed > 0 && Math.abs(wrap(r.direction - last.direction)) > 0.005);
  const due = r.speed > 0 && now - state.lastSentAt >= RESEND_MS;
  if (!(changed || due) || now - state.lastSentAt < MIN_SEND_MS) return;
  const msg = { type: 'control', direction: Math.round(r.direction * 1e4) / 1e4, speed: Math.round(r.speed * 10) / 10 };
  if (!send(msg)) return;
  state.lastControl = msg;
  state.lastSentAt = now;
  state.controls++;
  state.forceSend = false;
}

/** Release every key and send a standing request now (not waiting for the next animation frame). */
function standNow() {
  keys.clear();
  state.request = { direction: state.lastDirection, speed: 0, source: 'none' };
  if (state.mode !== 'stick' || !state.lastControl || !(state.lastControl.speed > 0)) return;
  const msg = { type: 'control', direction: state.lastControl.direction, speed: 0 };
  if (!send(msg)) return;
  state.lastControl = msg;
  state.lastSentAt = performance.now();
  state.controls++;
}

function requestText() {
  if (state.mode === 'path') return 'path mode: each character follows its path';
  const r = state.request;
  if (!(r.speed > 0)) return 'request: stand';
  const deg = THREE.MathUtils.radToDeg(r.direction);
  return `request: ${Math.round(r.speed)} cm/s towards ${deg.toFixed(0)}° (${r.source})`;
}

// ------------------------------------------------------------------------------ controls

function setupControls() {
  const blurAfter = (b, fn) => b.addEventListener('click', (e) => {
    fn(e);
    b.blur();   // Space and the arrows stay the page's keys
  });
  blurAfter(ui.stick, () => setMode('stick'));
  blurAfter(ui.path, () => setMode('path'));
  blurAfter(ui.reset, () => reset());
  blurAfter(ui.pause, () => setPaused(!state.paused));
  blurAfter(ui.reconnect, () => {
    clearErrors();
    connect();
  });
  ui.walk.addEventListener('input', () => setWalk(ui.walk.value));
  ui.walk.addEventListener('change', () => {
    setWalk(ui.walk.value);
    ui.walk.blur();
  });
  ui.follow.addEventListener('change', () => ui.follow.blur());
  window.addEventListener('keydown', onKeyDown);
  window.addEventListener('keyup', (e) => keys.delete(e.code));
  // no key stuck down while away, and no character walking on while the page is hidden (the
  // animation loop, which sends the requests, stops there)
  window.addEventListener('blur', standNow);
  document.addEventListener('visibilitychange', () => {
    if (document.hidden) standNow();
  });
}

function onKeyDown(e) {
  if (e.ctrlKey || e.metaKey || e.altKey) return;
  const tag = e.target && e.target.tagName;
  if (tag === 'SELECT' || tag === 'TEXTAREA' || (tag === 'INPUT' && e.target.type !== 'range'
    && e.target.type !== 'checkbox')) return;
  const c = e.code;
  if (MOVE[c] || c === 'ShiftLeft' || c === 'ShiftRight') {
    keys.add(c);
    if (MOVE[c]) e.preventDefault();   // no page scroll, no slider step
    return;
  }
  let handled = true;
  if (!e.repeat) {
    if (c === 'Space' || c === 'KeyP') setPaused(!state.paused);
    else if (c === 'KeyR') reset();
    else if (c === 'KeyM') setMode(state.mode === 'path' ? 'stick' : 'path');
    else if (c === 'KeyF') ui.follow.checked = !ui.follow.checked;
    else if (c === 'KeyH') ui.panel.classList.toggle('hidden');
    else if (c === 'Minus' || c === 'NumpadSubtract') setWalk(state.walk - 10);
    else if (c === 'Equal' || c === 'NumpadAdd') setWalk(state.walk + 10);
    else handled = false;
  } else {
    handled = c === 'Space';
  }
  if (handled) e.preventDefault();
}

// ------------------------------------------------------------------------------ camera

/** The characters' centroid (cm) [x, z], or null. */
function centroid() {
  let x = 0, z = 0, n = 0;
  for (const c of chars) {
    if (!ok2(c.rootNow)) continue;
    x += c.rootNow[0];
    z += c.rootNow[1];
    n++;
  }
  return n ? [x / n, z / n] : null;
}

/** The first view: every lane in sight, from behind and to the right of the characters. */
function fitCamera() {
  const xs = chars.map((c) => c.offset[0]);
  const span = (Math.max(...xs) - Math.min(...xs)) * CM;
  const orbit = arena.orbit, cam = arena.orbitCamera;
  const height = chars.reduce((m, c) => Math.max(m, c.heightCm), 30) * CM;
  state.targetY = clamp(0.45 * height, 0.15, 1.2);
  orbit.azimuth = Math.PI - 0.35;
  orbit.elevation = 0.36;
  // the lanes (and a body length each side) across the middle of the screen: on a wide
  // screen the panel and the cards cover about half of it
  const half = span / 2 + 1.2 * Math.max(0.5, height);
  const tan = Math.tan(THREE.MathUtils.degToRad(cam.fov) / 2);
  const free = cam.aspect > 1.2 ? 0.5 * cam.aspect : 0.8 * cam.aspect;
  orbit.radius = clamp(1.15 * half / (tan * free), 1.5 + 2 * height, 60);
}

function updateCamera(dt) {
  const orbit = arena.orbit;
  const c = centroid();
  if (c && !state.camInit && chars.every((x) => x.built)) {
    fitCamera();
    orbit.target.set(c[0] * CM, state.targetY, c[1] * CM);
    state.camInit = true;
    state.camOffset = [0, 0];
  } else if (c && ui.follow.checked) {
    // the target rides on the (already interpolated) centroid plus an offset that decays: a
    // teleport of the characters (reset, mode, recovery) or turning follow back on glides
    // instead of throwing the view; walking never lags, however slowly the page renders
    const o = state.camOffset, last = state.lastCentroid;
    if (!state.following) {
      o[0] = orbit.target.x - c[0] * CM;
      o[1] = orbit.target.z - c[1] * CM;
    } else if (last && Math.hypot(c[0] - last[0], c[1] - last[1]) * CM > 1.5) {
      o[0] += (last[0] - c[0]) * CM;
      o[1] += (last[1] - c[1]) * CM;
    }
    const k = Math.exp(-dt / 0.35);
    o[0] *= k;
    o[1] *= k;
    orbit.target.x = c[0] * CM + o[0];
    orbit.target.z = c[1] * CM + o[1];
    orbit.target.y += (state.targetY - orbit.target.y) * (1 - k);
  }
  state.following = !!(c && ui.follow.checked);
  state.lastCentroid = c;
  const t = orbit.target;
  const gx = Math.round(t.x), gz = Math.round(t.z);
  arena.grid.position.set(gx, 0, gz);
  if (arena.floor) arena.floor.position.set(gx, 0, gz);
  if (arena.scene.fog) {
    arena.scene.fog.near = orbit.radius + 2;
    arena.scene.fog.far = orbit.radius + 0.45 * GRID_M;
  }
  arena.orbitCamera.far = Math.max(80, orbit.radius + GRID_M);
  arena.orbitCamera.updateProjectionMatrix();
  const sun = arena.sun;
  if (sun) {
    const xs = chars.map((ch) => ch.offset[0] * CM);
    const r = Math.max(3, (xs.length ? (Math.max(...xs) - Math.min(...xs)) / 2 : 0) + 2.5);
    sun.target.position.set(t.x, 0, t.z);
    sun.position.set(t.x + 2.5, 5 + r, t.z + 2);
    const s = sun.shadow.camera;
    if (s.right !== r) {
      s.left = -r; s.right = r; s.top = r; s.bottom = -r; s.near = 0.5; s.far = 10 + 3 * r;
      s.updateProjectionMatrix();
    }
  }
}

// ------------------------------------------------------------------------------ loop

function updateHud(now) {
  const conn = state.conn;
  const f = state.latest;
  // frames over the last 3 s (a 1 s count jumps when the page stalls and frames bunch up)
  const arr = state.arrivals;
  while (arr.length && now - arr[0] > 3000) arr.shift();
  const fps = arr.length / Math.min(3, Math.max(0.5, (now - state.connectedAt) / 1000));
  const cs = conn ? conn.state : 'none';
  ui.detail.textContent = `${cs} · ${fmt(fps, 1)} frames/s · lag ${fmt(f ? f.lag : NaN, 2)} s`
    + ` · frame ${f ? fmt(f.i) : '–'} · sent ${state.sent}`
    + (state.gamepad ? ' · gamepad' : '');
  ui.request.textContent = requestText();
  for (const c of chars) c.hud(now, state.mode, state.runSpeed);
}

const debug = {
  /** The ready message (null before it). */
  get ready() { return state.info; },
  /** The latest frame message as received (null before the first). */
  get frame() { return state.frame; },
  get frames() { return state.frames; },
  /** Messages sent on this page (every type) and control messages among them. */
  get sent() { return state.sent; },
  get controls() { return state.controls; },
  get lastControl() { return state.lastControl; },
  get request() { return { ...state.request }; },
  get mode() { return state.mode; },
  get paused() { return state.paused; },
  get walkSpeed() { return state.walk; },
  get runSpeed() { return state.runSpeed; },
  /** 'none' | 'connecting' | 'open' | 'closing' | 'closed'. */
  get connection() { return state.conn ? state.conn.state : 'none'; },
  /** The page's WebSocket (to send raw messages from tests). */
  get socket() { return state.conn ? state.conn.ws : null; },
  get gamepad() { return state.gamepad; },
  /** Per character: name, kind, built, root (interpolated, cm), gammaShown, pathVisible, ... */
  get characters() { return chars.map((c) => c.info()); },
  errors: state.errors,
  closes: state.closes,
  restarts: state.restarts,
  rendered: 0,
  /** The camera's forward direction on the floor [x, z] from its matrix (W walks this way). */
  cameraForward() {
    arena.orbitCamera.getWorldDirection(_a);
    const n = Math.hypot(_a.x, _a.z) || 1;
    return [_a.x / n, _a.z / n];
  },
  rig(i) { return chars[i] ? chars[i].rig : null; },
  connect,
  arena,
};
window.__gfnnPlay = debug;

function loop() {
  const now = performance.now();
  const dt = state.lastNow === null ? 0 : Math.min(0.25, (now - state.lastNow) / 1000);
  state.lastNow = now;
  const gp = pollGamepad(dt);
  state.request = computeRequest(gp);
  maybeSend(now);
  const a = state.prev, b = state.latest;
  if (a && b) {
    const u = clamp((now - state.latestAt) / state.interval, 0, 1);
    chars.forEach((c, k) => c.update(a.chars[k], b.chars[k], u, state.mode));
  }
  updateCamera(dt);
  arena.render();
  const w = arena.container.clientWidth, h = arena.container.clientHeight;
  for (const c of chars) c.placeLabel(arena.orbitCamera, w, h, now);
  if (now - state.lastHud >= HUD_MS) {
    state.lastHud = now;
    updateHud(now);
  }
  debug.rendered++;
}

function init() {
  setupControls();
  attachOrbitDrag(arena, { onPan: () => { ui.follow.checked = false; } });
  setWalk(WALK_DEFAULT);
  arena.setView('orbit');
  arena.orbit.azimuth = Math.PI - 0.35;
  arena.orbit.elevation = 0.36;
  arena.orbit.target.set(0, 0.3, 0);
  arena.orbit.radius = 5;
  syncButtons();
  arena.renderer.setAnimationLoop(loop);
  connect();
}

init();
