// scene.js: the three.js scene of the live fight (docs/live.md, "Frames and units").
//
// World units are metres: every protocol position (scene frame, cm, y up, right-handed) is
// scaled by 0.01, nothing else changes, so the character, which the server places at
// (0, 0, -D), stands D/100 m in front of the player's start (the WebXR 'local-floor' origin).
//
// * CharacterRig: the 25 joints of `ready.skeleton` as joint spheres and cylinder bones (one
//   mesh each, created once; per frame only their transforms change), the head as a sphere,
//   the sword bone SwordHilt -> SwordTip as a blade. Any other skeleton works too (the viewer,
//   viewer.js: a 27-joint dog, CMU or Mixamo names): unknown names get default radii,
//   `build(skeleton, {radiusScale})` scales every radius, sides come from jointSide().
// * Sword: a handle, a guard and a blade along local +y; `setSegment(hilt, tip)` places it
//   (blade roll undefined: a round blade), `setPose(pos, quat)` with a full hand pose (a flat
//   blade whose cutting edge, local -y of the hand convention, is marked).
// * PlayerRig: the player's head marker, body capsule, hands and sword(s).
// * Flashes: short additive bursts at contact points.
// * Arena: renderer, lights, floor (1 m grid), the first-person and orbit cameras.

import * as THREE from './vendor/three.module.js';
import { CM } from './protocol.js';

const UP = new THREE.Vector3(0, 1, 0);
const _a = new THREE.Vector3();
const _b = new THREE.Vector3();
const _d = new THREE.Vector3();

/** Place a unit cylinder (height 1 along y, centred) between points a and b (metres). */
export function placeBone(mesh, a, b, radius) {
  _d.subVectors(b, a);
  const len = _d.length();
  if (!(len > 1e-5) || !Number.isFinite(len)) {
    mesh.visible = false;
    return;
  }
  mesh.visible = true;
  mesh.position.addVectors(a, b).multiplyScalar(0.5);
  mesh.quaternion.setFromUnitVectors(UP, _d.divideScalar(len));
  mesh.scale.set(radius, len, radius);
}

// ------------------------------------------------------------------------------ character

/** Bone radius (cm) by child joint name; the sword and the head are drawn separately. */
function boneRadiusCm(parentName, childName) {
  const n = childName.replace(/^(Left|Right)/, '');
  if (/^(Spine|Spine1|Spine2)$/.test(n)) return 10;
  if (n === 'Neck') return parentName === 'Spine2' ? 9 : 5;
  if (n === 'Head') return 5;
  if (n === 'Shoulder') return 5.5;
  if (n === 'Arm') return 5;
  if (n === 'ForeArm') return 4.2;
  if (n === 'Hand') return 3.4;
  if (n === 'UpLeg') return 7.5;
  if (n === 'Leg') return 6.5;
  if (n === 'Foot') return 5;
  if (n === 'ToeBase') return 3.6;
  return 3;
}

function jointRadiusCm(name) {
  const n = name.replace(/^(Left|Right)/, '');
  if (n === 'Hips') return 11;
  if (/^Spine/.test(n)) return 10;
  if (n === 'Neck') return 5.5;
  if (n === 'Hand') return 4.5;
  if (n === 'Arm' || n === 'Shoulder') return 5.5;
  if (n === 'UpLeg') return 8;
  if (n === 'Leg' || n === 'ForeArm') return 5.5;
  if (n === 'Foot') return 5.2;
  return 3.5;
}

const CHAR_COLOURS = {
  centre: 0xc9a27a,   // torso, head
  left: 0x7fa6d9,     // the character's left side (scene +x): bluish, to spot a mirror
  right: 0xd98a7f,    // the character's right side: reddish
  joint: 0xe8dccb,
};

const SIDE_WORD = { Left: 'Right', left: 'right', LEFT: 'RIGHT', Right: 'Left', right: 'left', RIGHT: 'LEFT' };
const SIDE_LETTER = { L: 'R', l: 'r', R: 'L', r: 'l' };

/**
 * Side of a joint name: 'left', 'right' or 'centre'. Names starting with Left / Right (the
 * fighter, the dog) decide alone; otherwise a side word or letter anywhere (mixamorig:LeftArm,
 * L_Hip, lfemur, Arm.L) counts only when `names` (all the skeleton's names) holds the mirrored
 * name, so that lowerback or Leg never pass for a left joint.
 */
export function jointSide(name, names = null) {
  if (name.startsWith('Left')) return 'left';
  if (name.startsWith('Right')) return 'right';
  if (!names) return 'centre';
  const has = names instanceof Set ? (n) => names.has(n) : (n) => names.includes(n);
  const word = /(Left|left|LEFT|Right|right|RIGHT)/.exec(name);
  if (word) {
    const m = name.slice(0, word.index) + SIDE_WORD[word[1]] + name.slice(word.index + word[1].length);
    if (has(m)) return /^l/i.test(word[1]) ? 'left' : 'right';
  }
  // a single letter: at the start or after a separator, before the end, a separator or a capital
  // (lowercase after it only at the very start: lfemur / rfemur)
  const re = /(^|[_.:\-\s])([LlRr])(?=$|[_.:\-\s]|[A-Z])|^([LlRr])(?=[a-z])/g;
  for (let m = re.exec(name); m; m = re.exec(name)) {
    const letter = m[2] || m[3];
    const at = m.index + (m[2] ? m[1].length : 0);
    const mirrored = name.slice(0, at) + SIDE_LETTER[letter] + name.slice(at + 1);
    if (has(mirrored)) return /l/i.test(letter) ? 'left' : 'right';
  }
  return 'centre';
}

export class CharacterRig {
  constructor(scene) {
    this.scene = scene;
    this.group = new THREE.Group();
    this.group.name = 'character';
    this.group.visible = false;
    scene.add(this.group);
    this.cyl = new THREE.CylinderGeometry(1, 1, 1, 14, 1);
    this.ball = new THREE.SphereGeometry(1, 18, 12);
    this.mats = {};
    for (const k of Object.keys(CHAR_COLOURS)) {
      this.mats[k] = new THREE.MeshStandardMaterial({ color: CHAR_COLOURS[k], roughness: 0.7, metalness: 0.05 });
    }
    this.names = [];
    this.parents = [];
    this.p = [];
  }

  /**
   * Build the meshes for `ready.skeleton` (names and parents); reuses nothing from before.
   * `radiusScale` multiplies every bone, joint and head radius (1: the fighter's sizes).
   */
  build(skeleton, { radiusScale = 1 } = {}) {
    this.clear();
    const names = Array.isArray(skeleton && skeleton.names) ? skeleton.names.map(String) : [];
    const parents = Array.isArray(skeleton && skeleton.parents) ? skeleton.parents.map(Number) : [];
    const n = Math.min(names.length, parents.length);
    this.names = names.slice(0, n);
    this.parents = parents.slice(0, n);
    this.p = this.names.map(() => new THREE.Vector3());
    this.hilt = this.names.indexOf('SwordHilt');
    this.tip = this.names.indexOf('SwordTip');
    this.headJ = this.names.indexOf('Head');
    this.headEnd = this.names.indexOf('HeadEnd');
    if (this.headEnd < 0 && this.headJ >= 0) {
      // no HeadEnd (the dog's HeadSite, other rigs): the head's only child, when a leaf
      const kids = (p) => this.parents.reduce((k, q, j) => (q === p ? [...k, j] : k), []);
      const hk = kids(this.headJ);
      if (hk.length === 1 && kids(hk[0]).length === 0) this.headEnd = hk[0];
    }
    const rs = Number.isFinite(radiusScale) && radiusScale > 0 ? radiusScale : 1;
    this.radiusScale = rs;
    const nameSet = new Set(this.names);
    this.bones = [];
    this.joints = [];
    for (let j = 0; j < n; j++) {
      const name = this.names[j];
      const pj = this.parents[j];
      const isSword = j === this.tip || j === this.hilt;
      if (!isSword && j !== this.headEnd) {
        const s = new THREE.Mesh(this.ball, this.mats.joint);
        s.scale.setScalar(jointRadiusCm(name) * rs * CM);
        s.castShadow = true;
        this.group.add(s);
        this.joints.push({ j, mesh: s });
      }
      if (pj < 0 || pj >= n || isSword || j === this.headEnd) continue;
      const mesh = new THREE.Mesh(this.cyl, this.mats[jointSide(name, nameSet)] || this.mats.centre);
      mesh.castShadow = true;
      this.group.add(mesh);
      this.bones.push({ a: pj, b: j, r: boneRadiusCm(this.names[pj], name) * rs * CM, mesh });
    }
    this.head = new THREE.Mesh(this.ball, this.mats.centre);
    this.head.castShadow = true;
    this.group.add(this.head);
    // the face: a small nose on the head's forward side, so the facing is visible
    this.nose = new THREE.Mesh(this.ball, this.mats.joint);
    this.nose.scale.setScalar(2.2 * rs * CM);
    this.group.add(this.nose);
    // the grip link RightHand -> SwordHilt is not a body part: draw it as a thin dark rod
    this.grip = new THREE.Mesh(this.cyl, new THREE.MeshStandardMaterial({ color: 0x333333 }));
    this.group.add(this.grip);
    this.sword = new Sword({ blade: 0xdfe6ee, handleBack: 10, handleFwd: 10, flat: false });
    this.group.add(this.sword.group);
  }

  clear() {
    for (const c of [...this.group.children]) this.group.remove(c);
    // what this rig made for itself (cyl, ball and mats are shared across builds)
    if (this.grip) this.grip.material.dispose();
    if (this.sword) this.sword.dispose();
    this.grip = null;
    this.sword = null;
    this.group.visible = false;
  }

  /** Pose from a Float32Array of joints (cm, scene frame); non-finite joints hide their bones. */
  update(jointsCm) {
    const n = this.names.length;
    if (!n) return;
    for (let j = 0; j < n; j++) {
      this.p[j].set(jointsCm[3 * j] * CM, jointsCm[3 * j + 1] * CM, jointsCm[3 * j + 2] * CM);
    }
    const ok = (j) => j >= 0 && Number.isFinite(this.p[j].x) && Number.isFinite(this.p[j].y)
      && Number.isFinite(this.p[j].z);
    for (const b of this.bones) {
      if (ok(b.a) && ok(b.b)) placeBone(b.mesh, this.p[b.a], this.p[b.b], b.r);
      else b.mesh.visible = false;
    }
    for (const s of this.joints) {
      s.mesh.visible = ok(s.j);
      if (s.mesh.visible) s.mesh.position.copy(this.p[s.j]);
    }
    this.updateHead(ok);
    const hand = this.parents[this.hilt];
    if (ok(this.hilt) && ok(hand)) placeBone(this.grip, this.p[hand], this.p[this.hilt], 1.2 * CM);
    else this.grip.visible = false;
    if (ok(this.hilt) && ok(this.tip)) this.sword.setSegment(this.p[this.hilt], this.p[this.tip]);
    else this.sword.group.visible = false;
    this.group.visible = true;
  }

  updateHead(ok) {
    const h = this.headJ, e = this.headEnd;
    if (!ok(h)) {
      this.head.visible = this.nose.visible = false;
      return;
    }
    this.head.visible = this.nose.visible = true;
    if (ok(e)) {
      _d.subVectors(this.p[e], this.p[h]);
      const len = _d.length();
      this.head.position.addVectors(this.p[h], this.p[e]).multiplyScalar(0.5);
      this.head.scale.set(0.42 * len, 0.56 * len, 0.42 * len);
      this.head.quaternion.setFromUnitVectors(UP, _d.divideScalar(Math.max(len, 1e-6)));
      // a nose on the side the shoulders face, so the character's facing reads at a glance
      const fwd = this.faceDirection();
      this.nose.position.copy(this.head.position).addScaledVector(fwd, 0.42 * len);
    } else {
      this.head.position.copy(this.p[h]);
      this.head.scale.setScalar(10 * (this.radiusScale || 1) * CM);
      this.nose.visible = false;
    }
  }

  /** Horizontal facing of the character from its shoulders (left - right) x up. */
  faceDirection() {
    const l = this.names.indexOf('LeftArm'), r = this.names.indexOf('RightArm');
    if (l < 0 || r < 0) return _a.set(0, 0, 1);
    _b.subVectors(this.p[l], this.p[r]);   // the character's right -> left
    _a.crossVectors(_b, UP);               // (left) x (up) = forward for x-left, y-up, z-forward
    _a.y = 0;
    if (!(_a.lengthSq() > 1e-8)) return _a.set(0, 0, 1);
    return _a.normalize();
  }
}

// ------------------------------------------------------------------------------ swords

export class Sword {
  /**
   * opts: blade colour, handleBack / handleFwd (cm: the handle around the segment's start),
   * flat (a flat blade with a marked edge for full hand poses), opacity.
   */
  constructor({ blade = 0xdfe6ee, handleBack = 14, handleFwd = 4, flat = false, opacity = 1,
    edge = 0xffcc33 } = {}) {
    this.handleBack = handleBack * CM;
    this.handleFwd = handleFwd * CM;
    this.group = new THREE.Group();
    this.group.visible = false;
    const transparent = opacity < 1;
    const metal = new THREE.MeshStandardMaterial({ color: blade, metalness: 0.6, roughness: 0.25,
      transparent, opacity, emissive: blade, emissiveIntensity: 0.15 });
    const dark = new THREE.MeshStandardMaterial({ color: 0x3a2a1c, roughness: 0.8, transparent, opacity });
    const brass = new THREE.MeshStandardMaterial({ color: 0xb08a3a, metalness: 0.5, roughness: 0.4,
      transparent, opacity });
    // everything along local +y, the hilt point at the origin
    const handle = new THREE.Mesh(new THREE.CylinderGeometry(1.5 * CM, 1.5 * CM, 1, 10), dark);
    handle.scale.y = this.handleBack + this.handleFwd;
    handle.position.y = (this.handleFwd - this.handleBack) / 2;
    // the cross-guard: across the edge for a flat blade, a disc for a round one
    const guard = new THREE.Mesh(flat ? new THREE.BoxGeometry(2.0 * CM, 2.2 * CM, 18 * CM)
      : new THREE.CylinderGeometry(4.5 * CM, 4.5 * CM, 1.4 * CM, 16), brass);
    guard.position.y = this.handleFwd;
    let bladeGeo;
    if (flat) {
      // width along model z (the edge at +z, which setPose maps to the hand's -y), thickness x
      bladeGeo = new THREE.BoxGeometry(0.6 * CM, 1, 4 * CM);
    } else {
      bladeGeo = new THREE.CylinderGeometry(0.9 * CM, 1.3 * CM, 1, 8);
    }
    bladeGeo.translate(0, 0.5, 0);
    this.blade = new THREE.Mesh(bladeGeo, metal);
    this.blade.position.y = this.handleFwd;
    this.blade.castShadow = true;
    this.group.add(handle, guard, this.blade);
    if (flat) {
      const edgeGeo = new THREE.BoxGeometry(0.8 * CM, 1, 0.5 * CM);
      edgeGeo.translate(0, 0.5, 2.1 * CM);
      this.edge = new THREE.Mesh(edgeGeo, new THREE.MeshBasicMaterial({ color: edge, transparent, opacity }));
      this.edge.position.y = this.handleFwd;
      this.group.add(this.edge);
    }
    this.inner = new THREE.Quaternion();
  }

  /** Free the blade's geometries and materials (a rig rebuilt at every fight makes a new one). */
  dispose() {
    this.group.traverse((o) => {
      if (o.geometry) o.geometry.dispose();
      if (o.material) o.material.dispose();
    });
  }

  setLength(len) {
    const l = Math.max(1e-3, len - this.handleFwd);
    this.blade.scale.y = l;
    if (this.edge) this.edge.scale.y = l;
  }

  /** The sword from `hilt` to `tip` (THREE.Vector3, metres). */
  setSegment(hilt, tip) {
    _d.subVectors(tip, hilt);
    const len = _d.length();
    if (!(len > 1e-4) || !Number.isFinite(len)) {
      this.group.visible = false;
      return;
    }
    this.group.visible = true;
    this.group.position.copy(hilt);
    this.group.quaternion.setFromUnitVectors(UP, _d.divideScalar(len));
    this.setLength(len);
  }

  /**
   * A full hand pose (docs/live.md hand convention: local +z along the blade, +y the blade's
   * back, the edge at -y): position (metres) and quaternion, blade length (metres).
   */
  setPose(pos, quat, len) {
    // the model's +y (blade) must map to the hand's +z and the model's +z (edge) to the
    // hand's -y: model = hand * R_x(+90 deg), as R_x(90) takes y -> z and z -> -y
    this.group.visible = true;
    this.group.position.copy(pos);
    this.group.quaternion.copy(quat).multiply(R_X90);
    this.setLength(len);
  }
}

const R_X90 = new THREE.Quaternion().setFromAxisAngle(new THREE.Vector3(1, 0, 0), Math.PI / 2);

// ------------------------------------------------------------------------------ player

export class PlayerRig {
  constructor(scene) {
    this.group = new THREE.Group();
    this.group.name = 'player';
    scene.add(this.group);
    const ghostMat = new THREE.MeshStandardMaterial({ color: 0x6fd3ff, transparent: true, opacity: 0.35,
      roughness: 0.6, depthWrite: false });
    this.head = new THREE.Mesh(new THREE.SphereGeometry(11 * CM, 20, 14), ghostMat);
    this.visor = new THREE.Mesh(new THREE.BoxGeometry(16 * CM, 6 * CM, 6 * CM),
      new THREE.MeshStandardMaterial({ color: 0x1b2b3a, roughness: 0.3 }));
    this.body = new THREE.Mesh(new THREE.CylinderGeometry(1, 1, 1, 20, 1, true), ghostMat);
    this.group.add(this.head, this.visor, this.body);
    // echoed sword (the server's reading of the player's sword, hilt -> tip)
    this.echo = new Sword({ blade: 0x9fe8ff, handleBack: 14, handleFwd: 4, flat: false });
    // local sword in human mode (drawn from the local input, no round trip)
    this.local = new Sword({ blade: 0xf4f7fb, handleBack: 14, handleFwd: 4, flat: true });
    this.group.add(this.echo.group, this.local.group);
    const handMat = new THREE.MeshStandardMaterial({ color: 0x5aa0c8, roughness: 0.6 });
    this.hands = [0, 1].map(() => {
      const m = new THREE.Mesh(new THREE.BoxGeometry(6 * CM, 6 * CM, 9 * CM), handMat);
      m.visible = false;
      this.group.add(m);
      return m;
    });
    this.heightCm = 175;
    this.firstPerson = false;
  }

  /** Echo from the frame (cm arrays or null): head marker, body capsule, echoed sword. */
  updateEcho(headCm, hiltCm, tipCm, { ghost = false } = {}) {
    const showBody = !this.firstPerson;
    if (headCm) {
      _a.set(headCm[0] * CM, headCm[1] * CM, headCm[2] * CM);
      this.head.position.copy(_a);
      this.visor.position.set(_a.x, _a.y + 1 * CM, _a.z - 9 * CM);
      const hipY = 0.53 * this.heightCm * CM;
      const top = _a.y - 12 * CM;
      this.body.position.set(_a.x, (top + hipY) / 2, _a.z);
      this.body.scale.set(15 * CM, Math.max(0.05, top - hipY), 15 * CM);
    }
    this.head.visible = this.visor.visible = showBody && !!headCm;
    this.body.visible = showBody && !!headCm;
    if (hiltCm && tipCm) {
      _a.set(hiltCm[0] * CM, hiltCm[1] * CM, hiltCm[2] * CM);
      _b.set(tipCm[0] * CM, tipCm[1] * CM, tipCm[2] * CM);
      this.echo.setSegment(_a, _b);
      setOpacity(this.echo.group, ghost ? 0.3 : 1);
    } else {
      this.echo.group.visible = false;
    }
  }

  /** The local sword from the top hand's pose (metres, quaternion) or hide it (null). */
  updateLocal(topPos, topQuat, lengthM, handPoses = []) {
    if (topPos && topQuat) this.local.setPose(topPos, topQuat, lengthM);
    else this.local.group.visible = false;
    for (let i = 0; i < this.hands.length; i++) {
      const hp = handPoses[i];
      this.hands[i].visible = !!hp;
      if (hp) {
        this.hands[i].position.copy(hp.pos);
        this.hands[i].quaternion.copy(hp.quat);
      }
    }
  }
}

function setOpacity(group, opacity) {
  group.traverse((o) => {
    if (o.material) {
      o.material.transparent = opacity < 1;
      o.material.opacity = opacity;
      o.material.depthWrite = opacity >= 1;
    }
  });
}

// ------------------------------------------------------------------------------ flashes

export const FLASH_COLOURS = {
  block: 0xffe45c,       // blades met
  hit_taken: 0x54ff8a,   // the player's blade entered the character
  hit_landed: 0xff3b3b,  // the character's blade reached the player
};

export class Flashes {
  constructor(scene, poolSize = 16) {
    const geo = new THREE.SphereGeometry(1, 16, 10);
    this.pool = [];
    for (let i = 0; i < poolSize; i++) {
      const mat = new THREE.MeshBasicMaterial({ color: 0xffffff, transparent: true, opacity: 0,
        blending: THREE.AdditiveBlending, depthWrite: false });
      const core = new THREE.Mesh(geo, mat);
      core.visible = false;
      core.renderOrder = 10;
      scene.add(core);
      this.pool.push({ mesh: core, t0: -1, dur: 0.45 });
    }
    this.next = 0;
  }

  /** A burst at `atCm` (scene frame, cm) of `kind`; starts at `whenMs`. */
  spawn(kind, atCm, whenMs) {
    if (!atCm) return;
    const f = this.pool[this.next];
    this.next = (this.next + 1) % this.pool.length;
    f.mesh.material.color.setHex(FLASH_COLOURS[kind] !== undefined ? FLASH_COLOURS[kind] : 0xffffff);
    f.mesh.position.set(atCm[0] * CM, atCm[1] * CM, atCm[2] * CM);
    f.t0 = whenMs;
    f.dur = kind === 'block' ? 0.35 : 0.5;
  }

  update(nowMs) {
    for (const f of this.pool) {
      if (f.t0 < 0) continue;
      const u = (nowMs - f.t0) / 1000 / f.dur;
      if (u < 0) {
        f.mesh.visible = false;
        continue;
      }
      if (u >= 1) {
        f.mesh.visible = false;
        f.t0 = -1;
        continue;
      }
      f.mesh.visible = true;
      f.mesh.scale.setScalar((3 + 11 * Math.sqrt(u)) * CM);
      f.mesh.material.opacity = 1 - u * u;
    }
  }
}

// ------------------------------------------------------------------------------ arena

/** A minimal orbit camera: drag to turn, wheel to zoom (no vendored OrbitControls needed). */
class Orbit {
  constructor(camera) {
    this.camera = camera;
    this.target = new THREE.Vector3(0, 1.1, -0.7);
    this.radius = 4.3;
    this.azimuth = THREE.MathUtils.degToRad(68);   // from +z toward +x: the player's right side
    this.elevation = THREE.MathUtils.degToRad(12);
    this.minRadius = 0.8;   // zoom limits (metres); the viewer widens them for large scenes
    this.maxRadius = 12;
  }

  frame(distanceCm) {
    this.target.set(0, 1.05, -0.5 * distanceCm * CM);
  }

  rotate(dxPx, dyPx) {
    this.azimuth -= dxPx * 0.006;
    this.elevation = THREE.MathUtils.clamp(this.elevation + dyPx * 0.005, -0.1, 1.45);
  }

  zoom(deltaY) {
    this.radius = THREE.MathUtils.clamp(this.radius * Math.exp(deltaY * 0.001), this.minRadius, this.maxRadius);
  }

  apply() {
    const c = Math.cos(this.elevation);
    this.camera.position.set(
      this.target.x + this.radius * c * Math.sin(this.azimuth),
      this.target.y + this.radius * Math.sin(this.elevation),
      this.target.z + this.radius * c * Math.cos(this.azimuth));
    this.camera.lookAt(this.target);
  }
}

const FP_FOV = 75;      // vertical field of view of the desktop first-person camera (degrees)
const ORBIT_FOV = 45;

export class Arena {
  /** `low`: no antialiasing, no shadows, pixel ratio 1 (software GL, slow machines). */
  constructor(container, { low = false } = {}) {
    this.container = container;
    this.renderer = new THREE.WebGLRenderer({ antialias: !low, preserveDrawingBuffer: false });
    this.renderer.setPixelRatio(low ? 1 : Math.min(window.devicePixelRatio || 1, 2));
    this.renderer.setSize(container.clientWidth, container.clientHeight);
    this.renderer.shadowMap.enabled = !low;
    this.renderer.shadowMap.type = THREE.PCFShadowMap;
    this.renderer.xr.enabled = true;
    this.renderer.xr.setReferenceSpaceType('local-floor');
    container.appendChild(this.renderer.domElement);

    this.scene = new THREE.Scene();
    this.scene.background = new THREE.Color(0x161a20);
    this.scene.fog = new THREE.Fog(0x161a20, 8, 22);
    this.addLights();
    this.addFloor();

    const aspect = container.clientWidth / Math.max(1, container.clientHeight);
    this.fpCamera = new THREE.PerspectiveCamera(FP_FOV, aspect, 0.02, 60);
    this.orbitCamera = new THREE.PerspectiveCamera(ORBIT_FOV, aspect, 0.05, 80);
    this.orbit = new Orbit(this.orbitCamera);
    this.orbit.apply();
    this.view = 'orbit';          // 'first' | 'orbit'
    this.setHead(new THREE.Vector3(0, 1.63, 0), new THREE.Quaternion());

    this.character = new CharacterRig(this.scene);
    this.player = new PlayerRig(this.scene);
    this.flashes = new Flashes(this.scene);
    this.addMarks(145);
    window.addEventListener('resize', () => this.resize());
  }

  addLights() {
    this.scene.add(new THREE.HemisphereLight(0xdde8ff, 0x3a3028, 1.1));
    const sun = new THREE.DirectionalLight(0xffffff, 2.0);
    sun.position.set(2.5, 5, 2);
    sun.target.position.set(0, 0, -0.7);
    sun.castShadow = true;
    sun.shadow.mapSize.set(1024, 1024);
    const s = sun.shadow.camera;
    s.left = -2.5; s.right = 2.5; s.top = 2.5; s.bottom = -2.5; s.near = 0.5; s.far = 12;
    this.scene.add(sun, sun.target);
    this.sun = sun;
  }

  addFloor() {
    const floor = new THREE.Mesh(new THREE.PlaneGeometry(40, 40),
      new THREE.MeshStandardMaterial({ color: 0x2a2f36, roughness: 0.95 }));
    floor.rotation.x = -Math.PI / 2;
    floor.receiveShadow = true;
    this.scene.add(floor);
    const grid = new THREE.GridHelper(20, 20, 0x6a7380, 0x444b55);   // 1 m squares
    grid.position.y = 0.001;
    this.scene.add(grid);
    this.floor = floor;
    this.grid = grid;
  }

  /** Floor rings under the player's start and the character (distance D in cm). */
  addMarks(distanceCm) {
    if (!this.marks) {
      const mat = new THREE.MeshBasicMaterial({ color: 0x88a0b8, transparent: true, opacity: 0.5,
        side: THREE.DoubleSide });
      const ring = new THREE.RingGeometry(0.28, 0.31, 40);
      ring.rotateX(-Math.PI / 2);
      this.marks = [new THREE.Mesh(ring, mat), new THREE.Mesh(ring, mat)];
      for (const m of this.marks) {
        m.position.y = 0.003;
        this.scene.add(m);
      }
    }
    this.marks[1].position.z = -distanceCm * CM;
  }

  /** A new fight: distance D (cm) and skeleton of the ready message. */
  onReady(ready) {
    const d = Number.isFinite(ready.distance_cm) ? ready.distance_cm : 145;
    this.addMarks(d);
    this.orbit.frame(d);
    this.orbit.apply();
    this.character.build(ready.skeleton);
  }

  /** The desktop player's head pose (metres): the first-person camera follows it. */
  setHead(pos, quat) {
    this.fpCamera.position.copy(pos);
    this.fpCamera.quaternion.copy(quat);
  }

  setView(view) {
    this.view = view === 'first' ? 'first' : 'orbit';
    this.player.firstPerson = this.view === 'first';
  }

  get camera() {
    return this.view === 'first' ? this.fpCamera : this.orbitCamera;
  }

  resize() {
    const w = this.container.clientWidth, h = Math.max(1, this.container.clientHeight);
    if (this.renderer.xr.isPresenting) return;
    this.renderer.setSize(w, h);
    // a WebXR session overwrites the cameras' projection: restore the desktop field of view
    this.fpCamera.fov = FP_FOV;
    this.orbitCamera.fov = ORBIT_FOV;
    for (const c of [this.fpCamera, this.orbitCamera]) {
      c.aspect = w / h;
      c.updateProjectionMatrix();
    }
  }

  render() {
    if (this.view === 'orbit') this.orbit.apply();
    this.renderer.render(this.scene, this.camera);
  }
}

// ------------------------------------------------------------------------------ pages without a fight

/**
 * An Arena for the pages that show characters only (the viewer, the play page): `?quality=low`
 * in the page's address turns antialiasing and shadows off (software GL, slow machines, tests);
 * the live fight's player marker and floor rings are hidden.
 */
export function plainArena(container, { minRadius = 0.3, maxRadius = 200 } = {}) {
  const params = new URLSearchParams(window.location.search);
  const arena = new Arena(container, { low: params.get('quality') === 'low' });
  arena.player.group.visible = false;
  for (const m of arena.marks || []) m.visible = false;
  arena.orbit.minRadius = minRadius;
  arena.orbit.maxRadius = maxRadius;
  return arena;
}

const GRID_LINE = new THREE.Color(0x444b55);
const GRID_AXIS = new THREE.Color(0x6a7380);   // the world's x = 0 and z = 0 lines

/**
 * A 1 m floor grid of `size` metres centred on (cx, cz) (whole metres), made of 1 m pieces:
 * software GL (SwiftShader) drops whole lines that cross the camera's near plane, which a
 * single line per grid row does whenever it passes under the camera. `axis`: draw the world's
 * x = 0 and z = 0 lines lighter (off for a grid that is moved with the camera).
 */
export function makeFloorGrid(size, cx = 0, cz = 0, { axis = true } = {}) {
  const h = size / 2, pos = [], col = [];
  for (let i = -h; i <= h; i++) {
    for (let k = -h; k < h; k++) {
      // a piece of the line x = cx + i (along z), then one of z = cz + i (along x)
      pos.push(cx + i, 0.001, cz + k, cx + i, 0.001, cz + k + 1);
      pos.push(cx + k, 0.001, cz + i, cx + k + 1, 0.001, cz + i);
      const cX = axis && cx + i === 0 ? GRID_AXIS : GRID_LINE, cZ = axis && cz + i === 0 ? GRID_AXIS : GRID_LINE;
      col.push(cX.r, cX.g, cX.b, cX.r, cX.g, cX.b, cZ.r, cZ.g, cZ.b, cZ.r, cZ.g, cZ.b);
    }
  }
  const geo = new THREE.BufferGeometry();
  geo.setAttribute('position', new THREE.Float32BufferAttribute(pos, 3));
  geo.setAttribute('color', new THREE.Float32BufferAttribute(col, 3));
  const grid = new THREE.LineSegments(geo, new THREE.LineBasicMaterial({ vertexColors: true, toneMapped: false }));
  grid.name = 'grid';
  grid.userData = { size, cx, cz };
  return grid;
}

/** Put `grid` in the arena in place of its current grid (disposed). */
export function replaceGrid(arena, grid) {
  if (arena.grid) {
    arena.scene.remove(arena.grid);
    arena.grid.geometry.dispose();
    arena.grid.material.dispose();
  }
  arena.grid = grid;
  arena.scene.add(grid);
}

// ------------------------------------------------------------------------------ orbit input

/**
 * Mouse control of `arena.orbit` on the renderer's canvas (the viewer's and the play page's):
 * drag turns, right-, middle- or Shift-drag pans (`onPan()` is called first, e.g. to stop a
 * camera follow), the wheel zooms.
 */
export function attachOrbitDrag(arena, { onPan = null } = {}) {
  const el = arena.renderer.domElement;
  let drag = null;
  el.addEventListener('contextmenu', (e) => e.preventDefault());
  el.addEventListener('pointerdown', (e) => {
    drag = { x: e.clientX, y: e.clientY, id: e.pointerId, pan: e.button === 2 || e.button === 1 || e.shiftKey };
    el.setPointerCapture(e.pointerId);
  });
  el.addEventListener('pointermove', (e) => {
    if (!drag || e.pointerId !== drag.id) return;
    const dx = e.clientX - drag.x, dy = e.clientY - drag.y;
    drag.x = e.clientX;
    drag.y = e.clientY;
    if (drag.pan) {
      if ((dx || dy) && onPan) onPan();
      panOrbit(arena, dx, dy);
    } else arena.orbit.rotate(dx, dy);
  });
  const end = (e) => {
    if (drag && e.pointerId === drag.id) drag = null;
  };
  el.addEventListener('pointerup', end);
  el.addEventListener('pointercancel', end);
  el.addEventListener('wheel', (e) => {
    e.preventDefault();
    arena.orbit.zoom(e.deltaY);
  }, { passive: false });
}

const _pa = new THREE.Vector3();
const _pb = new THREE.Vector3();

/** Move the orbit's target in the view plane so the floor follows the pointer (px). */
export function panOrbit(arena, dxPx, dyPx) {
  if (!dxPx && !dyPx) return;
  const cam = arena.orbitCamera, orbit = arena.orbit;
  const h = Math.max(1, arena.container.clientHeight);
  const perPx = (2 * orbit.radius * Math.tan(THREE.MathUtils.degToRad(cam.fov) / 2)) / h;
  _pa.setFromMatrixColumn(cam.matrixWorld, 0).multiplyScalar(-dxPx * perPx);
  _pb.setFromMatrixColumn(cam.matrixWorld, 1).multiplyScalar(dyPx * perPx);
  orbit.target.add(_pa).add(_pb);
}

export { THREE };
