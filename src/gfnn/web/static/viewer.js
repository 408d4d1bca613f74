// viewer.js: the motion viewer of `gfnn view FILE [FILE ...]` (src/gfnn/web/viewer.py).
//
// Loads GET /clips and every GET /clips/{i} ({names, parents, positions [T][J][3] cm y up,
// null where not finite, segments [{name, a, b}]}) and plays them in sync by time: clip i
// shows frame t * fps_i (interpolated between its two neighbouring frames, so that playback is
// smooth at the screen's rate), holding its last frame when shorter than the longest clip.
//
// The scene is the live client's (scene.js): the Arena (renderer, lights, 1 m floor grid,
// orbit camera) and one CharacterRig per clip, which works for any skeleton (joint spheres and
// cylinder bones from `parents`; its radii scaled to the clip's size). Clips stand side by side
// along x (each offset so that its whole-clip bounding box starts 50 cm after the previous
// one's), or overlaid at their own positions. Segments (the player's sword of a sword take)
// are drawn as a sword, others as thin rods; trails are the root's path on the floor.
//
// window.__gfnnViewer exposes the clips, the time, the transport state and frameOf(i) for
// tests and for the console.

import { CharacterRig, Sword, attachOrbitDrag, makeFloorGrid, placeBone, plainArena, replaceGrid, THREE } from './scene.js';
import { CM, fin, packPoints } from './protocol.js';

const $ = (id) => document.getElementById(id);

const GAP_CM = 50;                 // between two clips' bounding boxes, side by side
const FIGHTER_SIZE_CM = 175;       // the size the rig's radii are made for
const SPEEDS = [0.25, 0.5, 1, 2];
const PALETTE = ['#6fd3ff', '#ffc857', '#b392f0', '#7ee787', '#ff8b94', '#f0a35e', '#9aa8ff', '#5fe0c9'];

const ui = {
  panel: $('vpanel'), list: $('clip-list'), status: $('load-status'), error: $('error'),
  labels: $('labels'), overlay: $('opt-overlay'), follow: $('opt-follow'), trails: $('opt-trails'),
  loop: $('opt-loop'), frame: $('btn-frame'), back: $('btn-back'), play: $('btn-play'), fwd: $('btn-fwd'),
  timeline: $('timeline'), time: $('time-readout'), frameText: $('frame-readout'), speed: $('speed'),
};

// ?quality=low: no antialiasing and no shadows (software GL, slow machines, tests)
const params = new URLSearchParams(window.location.search);
const arena = plainArena($('viewport'), { minRadius: 0.3, maxRadius: 200 });

const state = {
  time: 0,            // seconds
  playing: false,
  speed: 1,
  loop: true,
  duration: 0,        // the longest clip's last frame time (s)
  scrubbing: false,   // the timeline is being dragged
  lastNow: null,
  ready: false,       // every clip loaded or failed
};

const clips = [];     // Clip, by server index
const errors = [];

// ------------------------------------------------------------------------------ clips

/** Interpolate point k of frame pair (f0, f1, u) of a packed array (stride 3*n) into out[o..o+2]. */
function lerpPoint(src, n, k, f0, f1, u, out, o) {
  const a = (f0 * n + k) * 3, b = (f1 * n + k) * 3;
  const aok = !Number.isNaN(src[a]), bok = !Number.isNaN(src[b]);
  if (aok && bok) {
    out[o] = src[a] + (src[b] - src[a]) * u;
    out[o + 1] = src[a + 1] + (src[b + 1] - src[a + 1]) * u;
    out[o + 2] = src[a + 2] + (src[b + 2] - src[a + 2]) * u;
    return true;
  }
  // one side missing: the nearest frame decides (missing -> hidden, never NaN on screen)
  const s = u < 0.5 ? (aok ? a : -1) : (bok ? b : -1);
  if (s < 0) {
    out[o] = out[o + 1] = out[o + 2] = NaN;
    return false;
  }
  out[o] = src[s]; out[o + 1] = src[s + 1]; out[o + 2] = src[s + 2];
  return true;
}

class Clip {
  constructor(meta, index) {
    this.index = index;
    this.meta = meta && typeof meta === 'object' ? meta : {};
    this.name = String(this.meta.name ?? `clip ${index}`);
    this.colour = PALETTE[index % PALETTE.length];
    this.status = 'loading';      // 'loading' | 'ready' | 'error'
    this.error = null;
    this.shown = true;
    this.offsetCm = 0;
    this.info = { index, name: this.name, fps: this.meta.fps, frames: this.meta.frames,
      joints: this.meta.joints, source: this.meta.source, units: this.meta.units, status: 'loading',
      error: null, offsetCm: 0, segments: [] };
  }

  /** Validate and pack the clip's JSON; throws an Error with a message for the page. */
  load(d) {
    if (!d || typeof d !== 'object') throw new Error('the clip is not a JSON object');
    const fps = Number(d.fps);
    if (!(fps > 0) || !Number.isFinite(fps)) throw new Error(`bad fps ${JSON.stringify(d.fps)}`);
    if (!Array.isArray(d.names) || !Array.isArray(d.parents) || d.names.length === 0) {
      throw new Error('no skeleton (names, parents)');
    }
    if (!Array.isArray(d.positions) || d.positions.length === 0) throw new Error('no frames');
    const J = Math.min(d.names.length, d.parents.length);
    const T = d.positions.length;
    this.fps = fps;
    this.T = T;
    this.J = J;
    this.names = d.names.slice(0, J).map(String);
    this.parents = d.parents.slice(0, J).map((p) => (Number.isInteger(p) && p >= 0 && p < J ? p : -1));
    this.pos = new Float32Array(T * J * 3).fill(NaN);
    let finite = 0;
    for (let t = 0; t < T; t++) {
      const fr = d.positions[t];
      if (!Array.isArray(fr)) continue;
      for (let j = 0; j < J; j++) {
        const p = fr[j];
        if (!Array.isArray(p)) continue;
        const x = fin(p[0]), y = fin(p[1]), z = fin(p[2]);
        if (Number.isNaN(x) || Number.isNaN(y) || Number.isNaN(z)) continue;
        const o = (t * J + j) * 3;
        this.pos[o] = x; this.pos[o + 1] = y; this.pos[o + 2] = z;
        finite++;
      }
    }
    if (!finite) throw new Error('no finite joint position in any frame');
    this.segments = (Array.isArray(d.segments) ? d.segments : []).filter((s) => s && typeof s === 'object')
      .map((s, k) => ({ name: String(s.name ?? `segment ${k}`), a: packPoints(s.a, T), b: packPoints(s.b, T) }));
    this.root = Math.max(0, this.parents.indexOf(-1));
    this.box = this.bounds();
    this.radiusScale = this.sizeScale();
    this.status = 'ready';
    this.duration = (T - 1) / fps;
    this.buf = new Float32Array(J * 3);
    this.segBuf = new Float32Array(6);
    this.segState = this.segments.map((s) => ({ name: s.name, visible: false, a: null, b: null }));
    Object.assign(this.info, { fps, frames: T, joints: J, status: 'ready', segments: this.segState });
  }

  /** The whole clip's bounding box (cm, finite joints and segment ends). */
  bounds() {
    const box = new THREE.Box3();
    const v = new THREE.Vector3();
    const add = (arr) => {
      for (let i = 0; i < arr.length; i += 3) {
        if (!Number.isNaN(arr[i])) box.expandByPoint(v.set(arr[i], arr[i + 1], arr[i + 2]));
      }
    };
    add(this.pos);
    for (const s of this.segments) {
      add(s.a);
      add(s.b);
    }
    return box;
  }

  /** Rig radius scale: the first frame's largest extent against the fighter's size. */
  sizeScale() {
    for (let t = 0; t < this.T; t++) {
      const box = new THREE.Box3();
      const v = new THREE.Vector3();
      for (let j = 0; j < this.J; j++) {
        const o = (t * this.J + j) * 3;
        if (!Number.isNaN(this.pos[o])) box.expandByPoint(v.set(this.pos[o], this.pos[o + 1], this.pos[o + 2]));
      }
      if (box.isEmpty()) continue;
      const s = box.getSize(v);
      const ext = Math.max(s.x, s.y, s.z);
      return ext > 0 ? THREE.MathUtils.clamp(ext / FIGHTER_SIZE_CM, 0.08, 4) : 1;
    }
    return 1;
  }

  /** Fractional frame at time t (s), held at the ends. */
  framePos(t) {
    return THREE.MathUtils.clamp(t * this.fps, 0, this.T - 1);
  }

  /** The nearest frame index at time t. */
  frameIndex(t) {
    return Math.min(this.T - 1, Math.max(0, Math.round(t * this.fps)));
  }

  /** Build the scene objects (once, after load). */
  buildScene(scene) {
    this.group = new THREE.Group();
    this.group.name = `clip ${this.index}`;
    scene.add(this.group);
    this.rig = new CharacterRig(scene);
    this.group.add(this.rig.group);          // reparented: the clip's offset moves it all
    this.rig.build({ names: this.names, parents: this.parents }, { radiusScale: this.radiusScale });
    const colour = new THREE.Color(this.colour);
    this.segDraw = this.segments.map((s) => {
      if (/sword|blade/i.test(s.name)) {
        const sword = new Sword({ blade: 0x9fe8ff, handleBack: 14, handleFwd: 4, flat: false });
        this.group.add(sword.group);
        return { sword, obj: sword.group };
      }
      const rod = new THREE.Mesh(new THREE.CylinderGeometry(1, 1, 1, 8, 1),
        new THREE.MeshStandardMaterial({ color: colour, emissive: colour, emissiveIntensity: 0.3 }));
      rod.visible = false;
      this.group.add(rod);
      return { rod, obj: rod };
    });
    this.trail = this.buildTrail(colour);
    this.trail.visible = false;
    this.group.add(this.trail);
    this.label = document.createElement('div');
    this.label.className = 'clip-label';
    this.label.style.setProperty('--c', this.colour);
    this.label.textContent = this.name;
    ui.labels.appendChild(this.label);
  }

  /** The root's path on the floor: segments between consecutive finite frames. */
  buildTrail(colour) {
    const pts = [];
    const J = this.J, r = this.root;
    for (let t = 1; t < this.T; t++) {
      const a = ((t - 1) * J + r) * 3, b = (t * J + r) * 3;
      if (Number.isNaN(this.pos[a]) || Number.isNaN(this.pos[b])) continue;
      pts.push(this.pos[a] * CM, 0.004, this.pos[a + 2] * CM, this.pos[b] * CM, 0.004, this.pos[b + 2] * CM);
    }
    const geo = new THREE.BufferGeometry();
    geo.setAttribute('position', new THREE.Float32BufferAttribute(pts, 3));
    return new THREE.LineSegments(geo, new THREE.LineBasicMaterial({ color: colour, transparent: true,
      opacity: 0.85 }));
  }

  setOffset(cm) {
    this.offsetCm = cm;
    this.info.offsetCm = cm;
    if (this.group) this.group.position.x = cm * CM;
  }

  /** Pose the rig, the segments and the label for time t (s). */
  update(t) {
    this.group.visible = this.shown;
    if (!this.shown) {
      this.label.style.display = 'none';
      for (const s of this.segState) s.visible = false;
      return;
    }
    const f = this.framePos(t);
    const f0 = Math.floor(f), f1 = Math.min(f0 + 1, this.T - 1), u = f - f0;
    for (let j = 0; j < this.J; j++) lerpPoint(this.pos, this.J, j, f0, f1, u, this.buf, 3 * j);
    this.rig.update(this.buf);
    const sb = this.segBuf;
    for (let k = 0; k < this.segments.length; k++) {
      const s = this.segments[k], d = this.segDraw[k], st = this.segState[k];
      const ok = lerpPoint(s.a, 1, 0, f0, f1, u, sb, 0) && lerpPoint(s.b, 1, 0, f0, f1, u, sb, 3);
      _a.set(sb[0] * CM, sb[1] * CM, sb[2] * CM);
      _b.set(sb[3] * CM, sb[4] * CM, sb[5] * CM);
      if (!ok) d.obj.visible = false;
      else if (d.sword) d.sword.setSegment(_a, _b);
      else placeBone(d.rod, _a, _b, 0.8 * CM);
      st.visible = ok && d.obj.visible;
      st.a = ok ? [sb[0] + this.offsetCm, sb[1], sb[2]] : null;
      st.b = ok ? [sb[3] + this.offsetCm, sb[4], sb[5]] : null;
    }
  }

  /** The root's current world position (metres) into v; false when it is hidden. */
  rootWorld(v) {
    const o = 3 * this.root;
    if (Number.isNaN(this.buf[o])) return false;
    v.set(this.buf[o] * CM, this.buf[o + 1] * CM, this.buf[o + 2] * CM);
    this.group.localToWorld(v);
    return true;
  }

  /** The current pose's box (world, metres); empty when nothing is finite. */
  poseBox(box) {
    box.makeEmpty();
    for (let j = 0; j < this.J; j++) {
      if (Number.isNaN(this.buf[3 * j])) continue;
      box.expandByPoint(_a.set(this.buf[3 * j] * CM, this.buf[3 * j + 1] * CM, this.buf[3 * j + 2] * CM));
    }
    if (!box.isEmpty()) box.translate(_b.set(this.offsetCm * CM, 0, 0));
    return box;
  }

  /** The name label above the current pose: its anchor in pixels (null when hidden); the
   *  label is moved there by spreadLabels. */
  placeLabel(camera, w, h) {
    const box = this.poseBox(_box);
    if (box.isEmpty() || !this.shown) {
      this.label.style.display = 'none';
      return null;
    }
    if (!this.rootWorld(_c)) box.getCenter(_c);
    _c.y = box.max.y + 0.12 * Math.max(0.5, this.radiusScale);
    _c.project(camera);
    if (_c.z > 1 || _c.z < -1 || Math.abs(_c.x) > 1.2 || Math.abs(_c.y) > 1.2) {
      this.label.style.display = 'none';
      return null;
    }
    this.label.style.display = '';
    return { clip: this, x: (_c.x * 0.5 + 0.5) * w, y: (-_c.y * 0.5 + 0.5) * h };
  }
}

/** Place the shown labels at their anchors, lifting one that would overlap a label already
 *  placed (lowest anchors first) until it clears them all: clips side by side or starting
 *  close together keep readable names. Returns the placed boxes (for tests). */
export function spreadLabels(anchors, gap = 2) {
  const placed = [];
  for (const a of anchors.filter(Boolean).sort((p, q) => q.y - p.y || p.x - q.x)) {
    const wd = a.clip.label.offsetWidth || 60, ht = a.clip.label.offsetHeight || 16;
    let bottom = a.y;
    for (let moved = true; moved;) {
      moved = false;
      for (const b of placed) {
        const overlapX = Math.abs(a.x - b.x) < (wd + b.w) / 2 + gap;
        const overlapY = bottom > b.bottom - b.h - gap && bottom - ht < b.bottom + gap;
        if (overlapX && overlapY) {
          bottom = b.bottom - b.h - gap;
          moved = true;
        }
      }
    }
    placed.push({ x: a.x, bottom, w: wd, h: ht, name: a.clip.name });
    a.clip.label.style.transform = `translate(${a.x.toFixed(1)}px, ${bottom.toFixed(1)}px) translate(-50%, -100%)`;
  }
  return placed;
}

const _a = new THREE.Vector3();
const _b = new THREE.Vector3();
const _c = new THREE.Vector3();
const _box = new THREE.Box3();

const readyClips = () => clips.filter((c) => c.status === 'ready');
const firstClip = () => clips.find((c) => c.status === 'ready') || null;

// ------------------------------------------------------------------------------ page

function showError(text) {
  errors.push(text);
  ui.error.hidden = false;
  const line = document.createElement('div');
  line.textContent = text;
  ui.error.appendChild(line);
}

function setStatus(text, cls = '') {
  ui.status.textContent = text;
  ui.status.className = `status ${cls}`;
}

function addRow(clip) {
  const li = document.createElement('li');
  li.className = 'clip-row loading';
  li.dataset.index = String(clip.index);
  const sw = document.createElement('span');
  sw.className = 'sw';
  sw.style.background = clip.colour;
  const cb = document.createElement('input');
  cb.type = 'checkbox';
  cb.checked = true;
  cb.title = 'show this clip';
  cb.addEventListener('change', () => {
    clip.shown = cb.checked;
    cb.blur();
  });
  const name = document.createElement('span');
  name.className = 'clip-name';
  name.textContent = clip.name;
  name.title = clip.meta.source ? String(clip.meta.source) : clip.name;
  const meta = document.createElement('span');
  meta.className = 'clip-meta';
  const m = clip.meta;
  meta.textContent = `${fmt(m.fps)} fps · ${m.frames ?? '?'} frames · ${m.joints ?? '?'} joints`
    + (m.units === 'm' ? ' · from m' : '');
  const fr = document.createElement('span');
  fr.className = 'clip-frame';
  li.append(sw, cb, name, meta, fr);
  ui.list.appendChild(li);
  clip.row = li;
  clip.frameEl = fr;
}

function fmt(v) {
  return typeof v === 'number' && Number.isFinite(v) ? String(Math.round(v * 1000) / 1000) : '?';
}

async function fetchJson(url) {
  let r;
  try {
    r = await fetch(url, { cache: 'no-store' });
  } catch (e) {
    throw new Error(`cannot reach the server (${e && e.message ? e.message : e}): is gfnn view running?`);
  }
  if (!r.ok) {
    let text = '';
    try {
      text = (await r.text()).slice(0, 200);
    } catch (e) { /* ignore */ }
    throw new Error(`HTTP ${r.status}${text ? `: ${text}` : ''}`);
  }
  try {
    return await r.json();
  } catch (e) {
    throw new Error('the answer is not JSON');
  }
}

async function loadAll() {
  let list;
  try {
    list = await fetchJson('/clips');
  } catch (e) {
    setStatus('no clips', 'bad');
    showError(`cannot load the clip list (/clips): ${e.message}`);
    state.ready = true;
    return;
  }
  if (!Array.isArray(list) || list.length === 0) {
    setStatus('no clips', 'bad');
    showError(Array.isArray(list) ? 'the server lists no clips: pass files to gfnn view'
      : 'the clip list (/clips) is not a JSON list');
    state.ready = true;
    return;
  }
  list.forEach((meta, k) => {
    const index = meta && Number.isInteger(meta.index) ? meta.index : k;
    const c = new Clip(meta, index);
    clips.push(c);
    addRow(c);
  });
  setStatus(`loading ${clips.length} clip(s) …`);
  await Promise.all(clips.map(async (c) => {
    try {
      c.load(await fetchJson(`/clips/${c.index}`));
      c.buildScene(arena.scene);
      c.row.classList.remove('loading');
    } catch (e) {
      c.status = 'error';
      c.error = e.message || String(e);
      Object.assign(c.info, { status: 'error', error: c.error });
      c.row.classList.remove('loading');
      c.row.classList.add('failed');
      c.frameEl.textContent = `failed: ${c.error}`;
      showError(`clip ${c.index} (${c.name}): ${c.error}`);
    }
  }));
  const ok = readyClips();
  state.duration = ok.reduce((m, c) => Math.max(m, c.duration), 0);
  ui.timeline.max = String(state.duration);
  layout();
  frameCamera(false);
  setStatus(ok.length === clips.length ? `${ok.length} clip(s)` : `${ok.length} of ${clips.length} clip(s) loaded`,
    ok.length ? 'ok' : 'bad');
  state.ready = true;
  if (params.get('play') === '1' && ok.length) setPlaying(true);
}

// ------------------------------------------------------------------------------ layout + camera

/** Side by side along x (each whole-clip box 50 cm after the previous one), or overlaid. */
function layout() {
  let cursor = null;
  for (const c of readyClips()) {
    if (ui.overlay.checked || c.box.isEmpty()) {
      c.setOffset(0);
      continue;
    }
    const off = cursor === null ? 0 : cursor + GAP_CM - c.box.min.x;
    c.setOffset(off);
    cursor = c.box.max.x + off;
  }
}

/** The visible clips' whole-clip boxes (world, metres). */
function sceneBox(box = new THREE.Box3()) {
  box.makeEmpty();
  for (const c of readyClips()) {
    if (!c.shown || c.box.isEmpty()) continue;
    _box.copy(c.box).translate(_a.set(c.offsetCm, 0, 0));
    box.union(_box);
  }
  if (!box.isEmpty()) {
    box.min.multiplyScalar(CM);
    box.max.multiplyScalar(CM);
  }
  return box;
}

/**
 * Floor grid (1 m), floor and sun shadow sized to cover every clip, the grid and the floor
 * out to `reach` metres (where the fog hides their edges).
 */
function fitFloor(reach = 0) {
  const box = sceneBox();
  if (box.isEmpty()) return;
  const cx = Math.round((box.min.x + box.max.x) / 2), cz = Math.round((box.min.z + box.max.z) / 2);
  const half = Math.max(box.max.x - cx, cx - box.min.x, box.max.z - cz, cz - box.min.z);
  // even: lines at whole metres; at most 400 lines a side
  const size = Math.min(400, Math.max(20, 2 * Math.ceil(Math.max(half + 3, 0.8 * reach))));
  const g = arena.grid && arena.grid.userData;
  if (!g || g.size !== size || g.cx !== cx || g.cz !== cz) {
    replaceGrid(arena, makeFloorGrid(size, cx, cz));
  }
  if (arena.floor) {   // a 40 m plane
    arena.floor.scale.setScalar(Math.max(1, (2 * Math.max(size, half + reach + 10)) / 40));
    arena.floor.position.set(cx, 0, cz);
  }
  const sun = arena.sun;
  if (sun) {
    const c = box.getCenter(_a);
    const r = Math.max(2.5, 0.5 * box.getSize(_b).length() + 0.5);
    sun.target.position.set(c.x, 0, c.z);
    sun.position.set(c.x + 2.5, 5 + r, c.z + 2);
    const s = sun.shadow.camera;
    s.left = -r; s.right = r; s.top = r; s.bottom = -r; s.near = 0.5; s.far = 10 + 3 * r;
    s.updateProjectionMatrix();
  }
}

/**
 * Fit the orbit camera on a box (metres): the target at its centre and the distance at which
 * all eight corners are inside the view for the current azimuth and elevation.
 */
function fitBox(box, margin = 1.12) {
  const orbit = arena.orbit, cam = arena.orbitCamera;
  const centre = box.getCenter(new THREE.Vector3());
  const ce = Math.cos(orbit.elevation);
  const dir = new THREE.Vector3(ce * Math.sin(orbit.azimuth), Math.sin(orbit.elevation), ce * Math.cos(orbit.azimuth));
  const right = new THREE.Vector3().crossVectors(new THREE.Vector3(0, 1, 0), dir).normalize();
  const up = new THREE.Vector3().crossVectors(dir, right);
  const tv = Math.tan(THREE.MathUtils.degToRad(cam.fov) / 2), th = tv * cam.aspect;
  let d = 0.5;
  for (let i = 0; i < 8; i++) {
    const q = new THREE.Vector3(i & 1 ? box.max.x : box.min.x, i & 2 ? box.max.y : box.min.y,
      i & 4 ? box.max.z : box.min.z).sub(centre);
    const z = q.dot(dir);
    d = Math.max(d, z + Math.abs(q.dot(right)) * margin / th, z + Math.abs(q.dot(up)) * margin / tv);
  }
  orbit.target.copy(centre);
  orbit.radius = THREE.MathUtils.clamp(d, orbit.minRadius, orbit.maxRadius);
  cam.far = Math.max(80, 4 * orbit.radius);
  cam.updateProjectionMatrix();
  const span = box.getSize(new THREE.Vector3()).length();
  const fog = new THREE.Fog(0x161a20, orbit.radius + 0.5 * span, 2.5 * orbit.radius + 2 * span + 6);
  arena.scene.fog = fog;
  fitFloor(fog.far + orbit.radius);
}

/** Frame the clips (F): all of them, or the first clip's current pose when following it. */
function frameCamera(follow = ui.follow.checked) {
  const first = firstClip();
  let box = null;
  if (follow && first && first.shown) {
    box = first.poseBox(new THREE.Box3());
    if (!box.isEmpty()) box.expandByVector(_a.set(0.6, 0.2, 0.6));
  }
  if (!box || box.isEmpty()) box = sceneBox();
  if (box.isEmpty()) return;
  if (box.min.y > 0) box.min.y = 0;          // keep the floor under the clips in view
  fitBox(box);
  arena.orbit.apply();
}

// ------------------------------------------------------------------------------ transport

function setPlaying(on) {
  if (on && !readyClips().length) return;
  if (on && !state.loop && state.time >= state.duration - 1e-9) state.time = 0;   // replay from the start
  state.playing = !!on;
  ui.play.classList.toggle('playing', state.playing);
  ui.play.setAttribute('aria-label', state.playing ? 'pause' : 'play');
}

function setTime(t) {
  const v = Number(t);
  state.time = Number.isFinite(v) ? THREE.MathUtils.clamp(v, 0, state.duration) : 0;
}

/** One frame of the first clip back (-1) or forward (+1); pauses. */
function step(n) {
  const c = firstClip();
  if (!c) return;
  setPlaying(false);
  const f = Math.round(state.time * c.fps);
  setTime((f + n) / c.fps);
}

function setSpeed(v) {
  const s = Number(v);
  state.speed = SPEEDS.includes(s) ? s : 1;
  ui.speed.value = String(state.speed);
}

function advance(dt) {
  if (!state.playing || state.scrubbing || !(state.duration > 0)) return;
  let t = state.time + dt * state.speed;
  if (t > state.duration) {
    if (state.loop) t %= state.duration;
    else {
      t = state.duration;
      setPlaying(false);
    }
  }
  state.time = t;
}

let lastReadout = '';
function updateReadouts() {
  const first = firstClip();
  const text = `${state.time.toFixed(3)} / ${state.duration.toFixed(3)} s`;
  let frame = 'frame – / –';
  if (first) frame = `frame ${first.frameIndex(state.time)} / ${first.T - 1} @ ${fmt(first.fps)} fps`;
  const key = text + frame + state.playing;
  if (!state.scrubbing) ui.timeline.value = String(state.time);
  if (key === lastReadout) return;
  lastReadout = key;
  ui.time.textContent = text;
  ui.frameText.textContent = frame;
  for (const c of readyClips()) {
    const i = c.frameIndex(state.time);
    c.frameEl.textContent = `frame ${i} / ${c.T - 1}${state.time > c.duration + 1e-9 ? ' (held)' : ''}`;
  }
}

// ------------------------------------------------------------------------------ controls

function setupControls() {
  const blurAfter = (el, fn) => el.addEventListener('click', (e) => {
    fn(e);
    el.blur();   // Space and the arrows stay the viewer's keys
  });
  blurAfter(ui.play, () => setPlaying(!state.playing));
  blurAfter(ui.back, () => step(-1));
  blurAfter(ui.fwd, () => step(1));
  blurAfter(ui.frame, () => frameCamera());
  ui.speed.addEventListener('change', () => {
    setSpeed(ui.speed.value);
    ui.speed.blur();
  });
  ui.loop.addEventListener('change', () => {
    state.loop = ui.loop.checked;
    ui.loop.blur();
  });
  ui.overlay.addEventListener('change', () => {
    layout();
    frameCamera();
    ui.overlay.blur();
  });
  ui.follow.addEventListener('change', () => {
    if (ui.follow.checked) frameCamera(true);
    ui.follow.blur();
  });
  ui.trails.addEventListener('change', () => ui.trails.blur());
  const tl = ui.timeline;
  tl.addEventListener('pointerdown', () => { state.scrubbing = true; });
  const endScrub = () => {
    state.scrubbing = false;
    tl.blur();
  };
  tl.addEventListener('pointerup', endScrub);
  tl.addEventListener('pointercancel', endScrub);
  tl.addEventListener('input', () => setTime(tl.value));
  tl.addEventListener('change', () => {
    setTime(tl.value);
    endScrub();
  });
  window.addEventListener('keydown', onKey);
}

function toggle(box) {
  box.checked = !box.checked;
  box.dispatchEvent(new Event('change'));
}

function onKey(e) {
  if (e.ctrlKey || e.metaKey || e.altKey) return;
  const tag = e.target && e.target.tagName;
  if (tag === 'SELECT' || tag === 'TEXTAREA' || (tag === 'INPUT' && e.target.type !== 'range'
    && e.target.type !== 'checkbox')) return;
  const k = e.key;
  let handled = true;
  if (k === ' ' || k === 'Spacebar') setPlaying(!state.playing);
  else if (k === 'ArrowLeft') step(e.shiftKey ? -10 : -1);
  else if (k === 'ArrowRight') step(e.shiftKey ? 10 : 1);
  else if (k === 'Home') setTime(0);
  else if (k === 'End') setTime(state.duration);
  else if (k === 'f' || k === 'F') frameCamera();
  else if (k === 'o' || k === 'O') toggle(ui.overlay);
  else if (k === 'r' || k === 'R') toggle(ui.follow);
  else if (k === 't' || k === 'T') toggle(ui.trails);
  else if (k === 'l' || k === 'L') toggle(ui.loop);
  else if (k === 'h' || k === 'H') ui.panel.classList.toggle('hidden');
  else if (k === '-' || k === '_') setSpeed(SPEEDS[Math.max(0, SPEEDS.indexOf(state.speed) - 1)]);
  else if (k === '+' || k === '=') setSpeed(SPEEDS[Math.min(SPEEDS.length - 1, SPEEDS.indexOf(state.speed) + 1)]);
  else handled = false;
  if (handled) e.preventDefault();   // no page scroll, no focused-button click, no slider step
}

// ------------------------------------------------------------------------------ loop

const debug = {
  /** Per clip: index, name, fps, frames, joints, status, error, offsetCm, segments (drawn now). */
  get clips() { return clips.map((c) => c.info); },
  errors,
  get time() { return state.time; },
  get playing() { return state.playing; },
  get speed() { return state.speed; },
  get loop() { return state.loop; },
  get duration() { return state.duration; },
  get ready() { return state.ready; },
  rendered: 0,
  /** The frame clip i shows now (nearest; held at its last frame), or null. */
  frameOf(i) {
    const c = clips.find((x) => x.index === i);
    return c && c.status === 'ready' ? c.frameIndex(state.time) : null;
  },
  /** Clip i's CharacterRig (scene.js), or null. */
  rig(i) {
    const c = clips.find((x) => x.index === i);
    return c && c.rig ? c.rig : null;
  },
  arena,
};
window.__gfnnViewer = debug;

function loop() {
  const now = performance.now();
  const dt = state.lastNow === null ? 0 : Math.min(0.25, (now - state.lastNow) / 1000);
  state.lastNow = now;
  advance(dt);
  const ok = readyClips();
  for (const c of ok) {
    c.update(state.time);
    c.trail.visible = ui.trails.checked && c.shown;
  }
  const first = ok[0];
  if (ui.follow.checked && first && first.shown && first.rootWorld(_c)) {
    arena.orbit.target.x = _c.x;
    arena.orbit.target.z = _c.z;
  }
  arena.render();
  const w = arena.container.clientWidth, h = arena.container.clientHeight;
  debug.labels = spreadLabels(ok.map((c) => c.placeLabel(arena.orbitCamera, w, h)));
  updateReadouts();
  debug.rendered++;
}

function init() {
  setupControls();
  attachOrbitDrag(arena);
  setSpeed(1);
  state.loop = ui.loop.checked;
  arena.setView('orbit');
  arena.orbit.azimuth = THREE.MathUtils.degToRad(28);
  arena.orbit.elevation = THREE.MathUtils.degToRad(16);
  arena.renderer.setAnimationLoop(loop);
  loadAll();
}

init();
