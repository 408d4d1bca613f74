// protocol.js: the WebSocket side of the live fight (docs/live.md, "Messages").
//
// One Connection per fight (the server plays one fight per connection). It parses the
// server's JSON messages defensively (a malformed or unknown message is counted and ignored,
// never thrown), hands `ready`, `frame`, `end` and `error` to the caller, and measures the
// incoming frame rate, the arrival jitter and the message rates for the HUD.
//
// Also here: the constants and helpers of the protocol's frames and units (scene frame in cm,
// y up, quaternions [x, y, z, w]) that the scene and the input modules share.

export const PROTOCOL = 1;
export const CM = 0.01;                    // protocol centimetres -> three.js metres
export const TRACK_MAX_HZ = 90;            // docs/live.md allows 240/s; we send at most 90
export const BOTS = ['steady', 'aggressive', 'cautious', 'feinter'];
export const CONDITIONS = ['C', 'A', 'D'];

/** URL of the server's WebSocket, next to the page (`/ws`). */
export function wsUrl(loc = window.location) {
  const scheme = loc.protocol === 'https:' ? 'wss:' : 'ws:';
  return `${scheme}//${loc.host}/ws`;
}

/** A finite number, or null. */
export function num(v) {
  return typeof v === 'number' && Number.isFinite(v) ? v : null;
}

/** [x, y, z] of finite numbers, or null (anything else in a message counts as missing). */
export function vec3(v) {
  if (!Array.isArray(v) || v.length < 3) return null;
  const x = num(v[0]), y = num(v[1]), z = num(v[2]);
  return x === null || y === null || z === null ? null : [x, y, z];
}

/** A finite number, or NaN. */
export const fin = (v) => (typeof v === 'number' && Number.isFinite(v) ? v : NaN);

/**
 * [N][3] points from a message (cm; entries or components null where not finite) ->
 * Float32Array N*3 for `n` points, NaN where missing (the viewer's clips, the play page's joints).
 */
export function packPoints(rows, n) {
  const out = new Float32Array(n * 3).fill(NaN);
  if (!Array.isArray(rows)) return out;
  for (let t = 0; t < Math.min(n, rows.length); t++) {
    const p = rows[t];
    if (!Array.isArray(p)) continue;
    const x = fin(p[0]), y = fin(p[1]), z = fin(p[2]);
    if (Number.isNaN(x) || Number.isNaN(y) || Number.isNaN(z)) continue;
    out[3 * t] = x; out[3 * t + 1] = y; out[3 * t + 2] = z;
  }
  return out;
}

/** Round to 0.01 (cm and quaternion components) to keep `track` messages short. */
function r2(v) {
  return Math.round(v * 100) / 100;
}

/** A device sample of `track`: 7 numbers [px, py, pz (cm), qx, qy, qz, qw] or null. */
export function device(posCm, quat) {
  if (!posCm || !quat) return null;
  const a = [posCm.x, posCm.y, posCm.z, quat.x, quat.y, quat.z, quat.w];
  return a.every(Number.isFinite) ? [r2(a[0]), r2(a[1]), r2(a[2]),
    Math.round(a[3] * 1e4) / 1e4, Math.round(a[4] * 1e4) / 1e4,
    Math.round(a[5] * 1e4) / 1e4, Math.round(a[6] * 1e4) / 1e4] : null;
}

/** Rate meter: events per second over a sliding window. */
class Rate {
  constructor(windowMs = 1000) {
    this.windowMs = windowMs;
    this.times = [];
  }
  hit(now) {
    this.times.push(now);
    this.trim(now);
  }
  trim(now) {
    while (this.times.length && now - this.times[0] > this.windowMs) this.times.shift();
  }
  perSecond(now) {
    this.trim(now);
    return this.times.length * 1000 / this.windowMs;
  }
  /** Standard deviation of the intervals in the window (ms), or null. */
  jitterMs() {
    const t = this.times;
    if (t.length < 3) return null;
    const d = [];
    for (let i = 1; i < t.length; i++) d.push(t[i] - t[i - 1]);
    const m = d.reduce((a, b) => a + b, 0) / d.length;
    return Math.sqrt(d.reduce((a, b) => a + (b - m) * (b - m), 0) / d.length);
  }
}

/**
 * One WebSocket to `/ws`. `handlers`: {onOpen(), onClose(code, reason), onReady(msg),
 * onFrame(msg), onEnd(msg), onError(msg), onIgnored(reason)}; all optional.
 */
export class Connection {
  constructor(url, handlers = {}) {
    this.url = url;
    this.h = handlers;
    this.ws = null;
    this.opening = Promise.reject(new Error('not opened'));
    this.opening.catch(() => null);
    this.started = false;          // `start` sent on this connection
    this.ended = false;            // `end` received
    this.stats = { in: 0, frames: 0, out: 0, tracks: 0, ignored: 0, bytesIn: 0 };
    this.frameRate = new Rate();
    this.inRate = new Rate();
    this.trackRate = new Rate();
  }

  get state() {
    if (!this.ws) return 'closed';
    return ['connecting', 'open', 'closing', 'closed'][this.ws.readyState];
  }

  get isOpen() {
    return !!this.ws && this.ws.readyState === WebSocket.OPEN;
  }

  /** Open the socket; resolves when open, rejects when it fails to open. */
  open() {
    this.opening = new Promise((resolve, reject) => {
      let settled = false;
      const ws = new WebSocket(this.url);
      this.ws = ws;
      ws.onopen = () => {
        settled = true;
        this.call('onOpen');
        resolve(this);
      };
      ws.onclose = (ev) => {
        this.call('onClose', ev.code, ev.reason);
        if (!settled) {
          settled = true;
          reject(new Error(`WebSocket closed before opening (code ${ev.code})`));
        }
      };
      ws.onerror = () => { /* a close event follows with the code */ };
      ws.onmessage = (ev) => this.receive(ev.data);
    });
    return this.opening;
  }

  close() {
    if (this.ws && this.ws.readyState <= WebSocket.OPEN) this.ws.close(1000, 'client');
  }

  /** Send one message object; false when the socket is not open. */
  send(msg) {
    if (!this.isOpen) return false;
    this.ws.send(JSON.stringify(msg));
    this.stats.out++;
    return true;
  }

  start(opts) {
    const ok = this.send({ type: 'start', ...opts });
    if (ok) this.started = true;
    return ok;
  }

  stop() {
    return this.send({ type: 'stop' });
  }

  /** `track` with head, left and right devices (each 7 numbers or null) and `t`, the
   *  sample's time in seconds on this page's clock (the server resamples by it). */
  track(head, left, right, tSeconds) {
    const msg = { type: 'track', head, left, right };
    if (Number.isFinite(tSeconds) && tSeconds >= 0) msg.t = Math.round(tSeconds * 1e4) / 1e4;
    const ok = this.send(msg);
    if (ok) {
      this.stats.tracks++;
      this.trackRate.hit(performance.now());
    }
    return ok;
  }

  call(name, ...args) {
    const f = this.h[name];
    if (typeof f === 'function') f(...args);
  }

  ignore(reason) {
    this.stats.ignored++;
    this.call('onIgnored', reason);
  }

  receive(data) {
    const now = performance.now();
    this.stats.in++;
    this.inRate.hit(now);
    if (typeof data !== 'string') return this.ignore('binary message');
    this.stats.bytesIn += data.length;
    let msg;
    try {
      msg = JSON.parse(data);
    } catch (e) {
      return this.ignore('not JSON');
    }
    if (!msg || typeof msg !== 'object' || typeof msg.type !== 'string') {
      return this.ignore('no type');
    }
    switch (msg.type) {
      case 'ready': return this.call('onReady', msg);
      case 'frame':
        this.stats.frames++;
        this.frameRate.hit(now);
        return this.call('onFrame', msg, now);
      case 'end':
        this.ended = true;
        return this.call('onEnd', msg);
      case 'error': return this.call('onError', msg);
      default: return this.ignore(`unknown type ${msg.type}`);
    }
  }

  /** Rates for the HUD: frames/s in, messages/s in, track/s out, frame jitter (ms). */
  rates() {
    const now = performance.now();
    return {
      fps: this.frameRate.perSecond(now),
      msgs: this.inRate.perSecond(now),
      tracks: this.trackRate.perSecond(now),
      jitter: this.frameRate.jitterMs(),
    };
  }
}
