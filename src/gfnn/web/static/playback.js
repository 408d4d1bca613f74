// playback.js: the character between the server's 30 fps frames (docs/live.md, "frame").
//
// Frames are buffered and shown one frame interval late, so the display (at the screen's
// refresh rate, 60-144 Hz, or the headset's) can interpolate linearly between the two frames
// around the playback time. The playback clock runs on the local clock and is pulled softly
// toward (newest frame time - delay), so network jitter does not make the character stutter;
// a gap of more than 0.25 s snaps it. Positions stay in the protocol's centimetres here.
//
// A frame with nulls never throws: a missing joint keeps its last value, a missing player
// device (untracked) is null in the sample, a missing `t` is replaced by the arrival clock.

import { num, vec3 } from './protocol.js';

const KEEP = 8;          // frames kept in the buffer
const SNAP_S = 0.25;     // playback clock snaps to the target beyond this error
const PULL_PER_S = 4.0;  // rate of the soft correction

function lerp3(out, a, b, u) {
  out[0] = a[0] + (b[0] - a[0]) * u;
  out[1] = a[1] + (b[1] - a[1]) * u;
  out[2] = a[2] + (b[2] - a[2]) * u;
  return out;
}

export class Playback {
  constructor(nJoints = 25) {
    this.n = nJoints;
    this.reset(30);
  }

  /** Forget every frame (a new fight); `fps` is the ready message's frame rate. */
  reset(fps) {
    this.fps = num(fps) && fps > 0 ? fps : 30;
    this.delay = 1.0 / this.fps + 0.008;
    this.buf = [];
    this.playT = null;
    this.lastNow = null;
    this.heldJoints = null;      // last finite value of every joint (cm)
    this.count = 0;
    this.out = {
      t: null,
      joints: new Float32Array(this.n * 3),
      hasCharacter: false,
      head: null, hilt: null, tip: null,
    };
    this.tmp = { head: new Float32Array(3), hilt: new Float32Array(3), tip: new Float32Array(3) };
  }

  /** Parse one `frame` message into the buffer. `nowMs`: its arrival (performance.now()). */
  push(msg, nowMs) {
    const joints = this.parseJoints(msg.character);
    const p = msg.player && typeof msg.player === 'object' ? msg.player : {};
    let t = num(msg.t);
    const last = this.buf.length ? this.buf[this.buf.length - 1] : null;
    if (t === null) t = last ? last.t + 1 / this.fps : nowMs / 1000;
    if (last && t < last.t - 1.0) this.buf = [];     // time went back: a restarted stream
    else if (last && t <= last.t) t = last.t + 1e-3;  // keep the buffer strictly increasing
    this.buf.push({ t, joints, head: vec3(p.head), hilt: vec3(p.hilt), tip: vec3(p.tip) });
    if (this.buf.length > KEEP) this.buf.shift();
    this.count++;
  }

  parseJoints(character) {
    if (!this.heldJoints) {
      if (!Array.isArray(character)) return null;
      this.heldJoints = new Float32Array(this.n * 3).fill(NaN);
    }
    const out = new Float32Array(this.heldJoints);
    if (Array.isArray(character)) {
      for (let j = 0; j < this.n; j++) {
        const v = vec3(character[j]);
        if (v) out.set(v, 3 * j);
      }
    }
    this.heldJoints = out;
    return out;
  }

  /** Advance the playback clock to `nowMs` and return the interpolated sample. */
  sample(nowMs) {
    const out = this.out;
    if (!this.buf.length) return out;
    const newest = this.buf[this.buf.length - 1].t;
    const target = newest - this.delay;
    const dt = this.lastNow === null ? 0 : Math.min(0.1, (nowMs - this.lastNow) / 1000);
    this.lastNow = nowMs;
    if (this.playT === null || Math.abs(target - this.playT) > SNAP_S) {
      this.playT = target;
    } else {
      this.playT += dt;
      this.playT += (target - this.playT) * Math.min(1, dt * PULL_PER_S);
    }
    const oldest = this.buf[0].t;
    this.playT = Math.min(Math.max(this.playT, oldest), newest);
    this.interpolate(this.playT);
    return out;
  }

  interpolate(t) {
    const buf = this.buf, out = this.out;
    let i = buf.length - 1;
    while (i > 0 && buf[i - 1].t > t) i--;
    const b = buf[i], a = i > 0 ? buf[i - 1] : b;
    const span = b.t - a.t;
    const u = span > 1e-6 ? Math.min(1, Math.max(0, (t - a.t) / span)) : 1;
    out.t = a.t + (b.t - a.t) * u;
    out.hasCharacter = false;
    if (a.joints && b.joints) {
      for (let k = 0; k < out.joints.length; k++) {
        out.joints[k] = a.joints[k] + (b.joints[k] - a.joints[k]) * u;
      }
      out.hasCharacter = Number.isFinite(out.joints[0]);
    } else if (b.joints) {
      out.joints.set(b.joints);
      out.hasCharacter = Number.isFinite(out.joints[0]);
    }
    for (const key of ['head', 'hilt', 'tip']) {
      const va = a[key], vb = b[key];
      if (va && vb) out[key] = lerp3(this.tmp[key], va, vb, u);
      else out[key] = (u < 0.5 ? va : vb) || null;
    }
  }
}
