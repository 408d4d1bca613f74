// input.js: the human player's tracked head and hands (docs/live.md, "track", "Frames and
// units", "Desktop controls").
//
// Both inputs return poses in the protocol's frames: positions in cm (scene frame), rotations
// in the recogniser's conventions:
//   * hands: local +z along the blade, +y the blade's back (the cutting edge faces -y);
//   * head:  local +z the look direction, +y up, +x the player's left (gfnn's facing-+z
//     convention, the one gfnn.gesture.body reads the heading from).
// three.js cameras and WebXR poses look along their local -z, and a WebXR grip has the
// controller's length along its -z, so both are turned by R_y(180 deg) before sending.
//
// DesktopInput: the mouse. The sword hand moves on a vertical plane in front of the head,
// following the pointer; the blade points from a pivot below and behind the hand through the
// hand, so a drag across the screen sweeps the blade (a cut); the other hand sits 10 cm down
// the hilt. The constants put the pointer's centre at the guard of the recogniser's
// simulated players (gfnn.gesture.procedural: hand ~0.69 x height above the floor, ~40 cm in
// front, blade 20-55 deg forward of vertical, edge toward the opponent).
//
// XRInput: a WebXR session's viewer pose (head) and grips (hands), by handedness. Four grip
// slots, so that hands tracked beside the controllers (or any third source) cannot take the
// sword hand's slot; per hand a controller is preferred to a tracked hand.
// installFloorSpace: the session's reference space, 'local-floor' where the device has it, else
// 'local' lowered by the player's eye height; a recentring ('reset') is reported so that the
// caller can send the devices as untracked for a moment.

import * as THREE from './vendor/three.module.js';

export const R_Y180 = new THREE.Quaternion(0, 1, 0, 0);

/** Desktop mapping, cm, relative to the eye (x toward the sword side, y up, z backward). */
export const DESKTOP = {
  eyeRatio: 0.94,          // eye height / player height (~165 cm for 175 cm)
  guardSide: 6,            // hand at the pointer's centre: this far to the sword side,
  guardDrop: 40,           // ... this far below the eye,
  plane: 32,               // ... on a plane this far in front (plus the bulge),
  bulge: 6,                // the plane bulges forward at the centre (cuts arc forward)
  rangeX: 55,              // pointer at the screen's edge: this far from the centre
  rangeY: 48,
  pivotSide: 14,           // the blade's pivot: to the sword side,
  pivotDrop: 70,           // ... below the eye,
  pivotFront: 10,          // ... and in front of the eye (still ~30 cm behind the hand)
  gripSpacing: 10,         // the other hand, down the hilt
  smoothS: 0.025,          // hand follows the pointer with this time constant (arm inertia)
};

const _x = new THREE.Vector3();
const _y = new THREE.Vector3();
const _z = new THREE.Vector3();
const _m = new THREE.Matrix4();
const _goal = new THREE.Vector3();
const _pivot = new THREE.Vector3();
const _dir = new THREE.Vector3();
const BACK_REF = new THREE.Vector3(0, 1, 1).normalize();   // the blade's back: up and toward the player

/**
 * The hand quaternion of a blade pointing along `dir` (unit, scene frame) held by a desktop
 * player: +z along the blade, +y the back, up and toward the player (the edge faces the
 * opponent at -z), +x = y x z.
 */
export function bladeQuaternion(dir, out = new THREE.Quaternion()) {
  _z.copy(dir).normalize();
  _y.copy(BACK_REF).addScaledVector(_z, -BACK_REF.dot(_z));
  if (_y.lengthSq() < 1e-6) _y.set(0, 1, 0).addScaledVector(_z, -_z.y);
  _y.normalize();
  _x.crossVectors(_y, _z);
  _m.makeBasis(_x, _y, _z);
  return out.setFromRotationMatrix(_m);
}

function pose() {
  return { pos: new THREE.Vector3(), quat: new THREE.Quaternion() };
}

export class DesktopInput {
  constructor(target = window) {
    this.ndc = new THREE.Vector2(0, 0);       // pointer, -1..1, y up
    this.moved = false;
    this.configure({});
    this.hand = null;                          // smoothed top hand (cm)
    this.head = pose();
    this.top = pose();
    this.other = pose();
    this.onMove = (ev) => this.pointer(ev.clientX, ev.clientY);
    target.addEventListener('pointermove', this.onMove, { passive: true });
  }

  /** hand: 'right' | 'left'; heightCm: the player's height; swordCm: the blade length. */
  configure({ hand = 'right', heightCm = 175, swordCm = 92 }) {
    this.handName = hand === 'left' ? 'left' : 'right';
    this.side = this.handName === 'right' ? 1 : -1;   // the player faces -z: their right is +x
    this.heightCm = heightCm;
    this.swordCm = swordCm;
    this.eye = new THREE.Vector3(0, DESKTOP.eyeRatio * heightCm, 0);
  }

  pointer(clientX, clientY) {
    const w = Math.max(1, window.innerWidth), h = Math.max(1, window.innerHeight);
    this.ndc.set(THREE.MathUtils.clamp(2 * clientX / w - 1, -1, 1),
      THREE.MathUtils.clamp(1 - 2 * clientY / h, -1, 1));
    this.moved = true;
  }

  /** Where the top hand goes for the current pointer (cm). */
  target(out) {
    const D = DESKTOP, nx = this.ndc.x, ny = this.ndc.y;
    const r2 = Math.min(1, nx * nx + ny * ny);
    return out.set(this.eye.x + this.side * D.guardSide + nx * D.rangeX,
      this.eye.y - D.guardDrop + ny * D.rangeY,
      this.eye.z - D.plane - D.bulge * (1 - r2));
  }

  /** Advance by dt seconds; returns {head, left, right, top} poses (cm, gfnn conventions). */
  update(dtS) {
    const D = DESKTOP;
    const goal = this.target(_goal);
    if (!this.hand) this.hand = goal.clone();
    else this.hand.lerp(goal, 1 - Math.exp(-Math.max(0, dtS) / D.smoothS));
    // head: fixed, looking -z (camera identity), sent turned by R_y(180)
    this.head.pos.copy(this.eye);
    this.head.quat.copy(R_Y180);
    const pivot = _pivot.set(this.eye.x + this.side * D.pivotSide, this.eye.y - D.pivotDrop,
      this.eye.z - D.pivotFront);
    const dir = _dir.subVectors(this.hand, pivot).normalize();
    this.top.pos.copy(this.hand);
    bladeQuaternion(dir, this.top.quat);
    this.other.pos.copy(this.hand).addScaledVector(dir, -D.gripSpacing);
    this.other.quat.copy(this.top.quat);
    const right = this.handName === 'right' ? this.top : this.other;
    const left = this.handName === 'right' ? this.other : this.top;
    return { head: this.head, left, right, top: this.top };
  }
}

/** three.js controller slots XRInput asks for: three gives each new input source the first
 * free slot and ignores sources beyond the last, so two slots could both go to tracked hands.
 * (Never call renderer.xr.getHand(i): three then stops updating a tracked hand's grip, and
 * the hand-only fallback of XRInput.grip would see it frozen.) */
export const XR_GRIP_SLOTS = 4;

export class XRInput {
  /** Grips 0..XR_GRIP_SLOTS-1 of `renderer.xr`, added to `scene` so three updates them every
   * XR frame; each remembers its source's handedness and whether the source is a tracked hand. */
  constructor(renderer, scene) {
    this.renderer = renderer;
    this.grips = Array.from({ length: XR_GRIP_SLOTS }, (_, i) => {
      const g = renderer.xr.getControllerGrip(i);
      g.userData.handedness = null;
      g.userData.isHand = false;
      g.addEventListener('connected', (ev) => {
        g.userData.handedness = (ev.data && ev.data.handedness) || null;
        g.userData.isHand = !!(ev.data && ev.data.hand);
      });
      g.addEventListener('disconnected', () => { g.userData.handedness = null; g.userData.isHand = false; });
      scene.add(g);
      return g;
    });
    this.head = pose();
    this.hands = { left: pose(), right: pose() };
  }

  /** The grip of a hand ('left' | 'right') when tracked this frame, else null: a controller's
   * grip before a tracked hand's, then the lowest slot. */
  grip(handedness) {
    const mine = this.grips.filter((g) => g.userData.handedness === handedness && g.visible);
    return mine.find((g) => !g.userData.isHand) || mine[0] || null;
  }

  /**
   * Poses of this XR frame (cm, gfnn conventions) or null per device:
   * {head, left, right} plus `gripsM` (the raw grips, metres) for drawing.
   */
  sample(frame) {
    const out = { head: null, left: null, right: null };
    const ref = this.renderer.xr.getReferenceSpace();
    const vp = frame && ref ? frame.getViewerPose(ref) : null;
    if (vp) {
      const p = vp.transform.position, o = vp.transform.orientation;
      this.head.pos.set(p.x * 100, p.y * 100, p.z * 100);
      this.head.quat.set(o.x, o.y, o.z, o.w).multiply(R_Y180);
      out.head = this.head;
    }
    for (const side of ['left', 'right']) {
      const g = this.grip(side);
      if (!g) continue;
      const h = this.hands[side];
      h.pos.copy(g.position).multiplyScalar(100);
      h.quat.copy(g.quaternion).multiply(R_Y180);
      out[side] = h;
    }
    return out;
  }
}

/** Eye height (m) assumed above the floor when a device has no 'local-floor' space and the
 * caller gives none (DESKTOP.eyeRatio x 175 cm, the form's default height). */
export const STANDING_EYE_M = 1.645;

/**
 * The reference space type to start an immersive `session` with, read from its
 * `enabledFeatures` without waiting: 'local-floor' when the device granted it, else 'local'
 * (every immersive session has it); null when the browser does not list the features.
 */
export function floorType(session) {
  const f = session && session.enabledFeatures;
  if (!f || typeof f.includes !== 'function') return null;
  return f.includes('local-floor') ? 'local-floor' : 'local';
}

/** floorType by asking: 'local-floor' if the session hands one out, else 'local'. */
export async function probeFloorType(session) {
  try {
    await session.requestReferenceSpace('local-floor');
    return 'local-floor';
  } catch (e) {
    return 'local';
  }
}

/**
 * Start `xr`'s (a three.js WebXRManager's) sessions on a floor-level space. Its setSession is
 * wrapped: the reference space type three requests is 'local-floor' where the device has it,
 * else 'local' (three.js alone asks for 'local-floor' and, refused, never starts the session),
 * chosen from the session's enabledFeatures so that three registers its own session listeners
 * (input sources, select, end) at once. Only where a browser does not list the features is
 * the type probed first, and the session's input sources are then announced to three again,
 * in case the device did so while three was not listening yet.
 * On 'sessionstart' (three has its space by then, and no frame has been drawn): for 'local',
 * whose origin is the head's start, three is given that space lowered by `eyeM()` metres, so
 * that y is still the height above an (assumed) floor; and the space's 'reset' (the user
 * recentred, the poses jump with the new origin; for 'local', the floor is assumed again below
 * the head's new place) calls `onReset(info)`.
 * `onSpace(info)`: once per session, info = {type, fallback, probed}; `onError(e)`: the start
 * failed (the session is ended, not left open without a render loop, and the error rethrown).
 * `Transform`: XRRigidTransform (a parameter for tests). Returns `xr`.
 */
export function installFloorSpace(xr, {
  eyeM = () => STANDING_EYE_M, onSpace = () => {}, onReset = () => {}, onError = () => {},
  Transform = globalThis.XRRigidTransform,
} = {}) {
  const setSession = xr.setSession.bind(xr);
  let current = null;
  xr.setSession = async (session) => {
    current = null;
    if (!session) return setSession(session);
    try {
      let type = floorType(session);
      const probed = type === null;
      if (probed) type = await probeFloorType(session);
      current = { type, fallback: type !== 'local-floor', probed };
      xr.setReferenceSpaceType(type);
      onSpace(current);
      await setSession(session);
      if (probed && session.inputSources && session.inputSources.length) {
        const ev = new Event('inputsourceschange');   // three skips the sources it already has
        ev.added = Array.from(session.inputSources);
        ev.removed = [];
        session.dispatchEvent(ev);
      }
    } catch (e) {
      current = null;
      try { await session.end(); } catch (_) { /* already ended */ }
      onError(e);
      throw e;
    }
  };
  xr.addEventListener('sessionstart', () => {
    if (!current) return;
    const info = current;
    const base = xr.getReferenceSpace();
    base.addEventListener('reset', () => onReset(info));
    if (info.fallback) {
      const eye = Number(eyeM());
      const y = Number.isFinite(eye) && eye > 0 ? eye : STANDING_EYE_M;
      info.eyeM = y;
      xr.setReferenceSpace(base.getOffsetReferenceSpace(new Transform({ x: 0, y: -y, z: 0 })));
    }
  });
  return xr;
}
