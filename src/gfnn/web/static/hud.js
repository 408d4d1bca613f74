// hud.js: the overlay of the live fight (docs/live.md, "frame", "end", "Online outcomes").
//
// The HUD shows the behaviour state, the animation, the recognised gesture with its
// progress, the running score, the incoming frame rate and message rates, and a short event
// log; the summary panel shows an `end` message's key numbers on top and the full JSON
// below (collapsible). DOM writes happen only when a value changes.

const LOG_MAX = 60;

const $ = (id) => document.getElementById(id);

function fmt(v, digits = 0) {
  if (v === null || v === undefined) return '–';
  if (typeof v === 'number') return Number.isFinite(v) ? v.toFixed(digits) : '–';
  return String(v);
}

export class Hud {
  constructor() {
    this.el = {
      state: $('hud-state'), anim: $('hud-anim'), gesture: $('hud-gesture'),
      bar: $('hud-progress-bar'), progress: $('hud-progress'), t: $('hud-time'),
      frames: $('hud-frames'), fps: $('hud-fps'), rates: $('hud-rates'), log: $('event-log'),
      flash: $('screen-flash'),
    };
    this.scoreEls = {};
    for (const k of ['strikes', 'blocks', 'hits_taken', 'attacks', 'hits_landed']) {
      this.scoreEls[k] = $(`score-${k}`);
    }
    this.cache = new Map();
    this.seconds = null;
  }

  set(el, text) {
    if (!el) return;
    if (this.cache.get(el) === text) return;
    this.cache.set(el, text);
    el.textContent = text;
  }

  reset(ready) {
    this.seconds = ready && Number.isFinite(ready.seconds) ? ready.seconds : null;
    this.set(this.el.state, '–');
    this.set(this.el.anim, '–');
    this.set(this.el.gesture, '–');
    this.setProgress(0);
    for (const el of Object.values(this.scoreEls)) this.set(el, '0');
    this.set(this.el.frames, '0');
    if (this.el.log) this.el.log.textContent = '';
  }

  setProgress(p) {
    const v = Math.max(0, Math.min(1, Number.isFinite(p) ? p : 0));
    const pct = `${(v * 100).toFixed(0)}%`;
    if (this.el.bar && this.cache.get(this.el.bar) !== pct) {
      this.cache.set(this.el.bar, pct);
      this.el.bar.style.width = pct;
    }
    this.set(this.el.progress, v.toFixed(2));
  }

  /** One `frame` message (any field may be missing or null). */
  frame(msg, frameCount) {
    this.set(this.el.state, msg.state == null ? '–' : String(msg.state));
    this.set(this.el.anim, msg.anim == null ? '–' : String(msg.anim));
    const g = msg.gesture && typeof msg.gesture === 'object' ? msg.gesture : null;
    this.set(this.el.gesture, g && g.label != null ? String(g.label) : '–');
    this.setProgress(g ? Number(g.progress) : 0);
    const s = msg.score && typeof msg.score === 'object' ? msg.score : {};
    for (const [k, el] of Object.entries(this.scoreEls)) this.set(el, fmt(s[k]));
    const t = Number(msg.t);
    const left = this.seconds !== null && Number.isFinite(t) ? ` / ${this.seconds.toFixed(0)}` : '';
    this.set(this.el.t, Number.isFinite(t) ? `${t.toFixed(1)}${left} s` : '–');
    this.set(this.el.frames, String(frameCount));
    if (Array.isArray(msg.events)) {
      for (const e of msg.events) this.log(String(e), Number.isFinite(t) ? t : null);
    }
  }

  rates(r) {
    this.set(this.el.fps, `${fmt(r.fps)} /s`);
    const j = r.jitter === null ? '–' : `${r.jitter.toFixed(1)} ms`;
    this.set(this.el.rates, `in ${fmt(r.msgs)} msg/s · jitter ${j} · track out ${fmt(r.tracks)}/s`);
  }

  /** Append a line to the event log (newest at the bottom, at most LOG_MAX lines). */
  log(text, t = null, cls = '') {
    const log = this.el.log;
    if (!log) return;
    const line = document.createElement('div');
    line.className = `ev ${cls || kindClass(text)}`;
    line.textContent = t === null ? text : `${t.toFixed(2)}  ${text}`;
    log.appendChild(line);
    while (log.childElementCount > LOG_MAX) log.removeChild(log.firstChild);
    log.scrollTop = log.scrollHeight;
  }

  /** Red screen-edge flash when the character's blade reaches the player (first person). */
  screenFlash(kind) {
    const el = this.el.flash;
    if (!el) return;
    el.className = '';
    void el.offsetWidth;   // restart the CSS animation
    el.className = `flash-${kind}`;
  }
}

function kindClass(text) {
  if (text.startsWith('player_attack')) return 'ev-player';
  if (/hit|block/.test(text)) return 'ev-contact';
  if (/attack/.test(text)) return 'ev-char';
  return '';
}

// ------------------------------------------------------------------------------ summary

/** The key numbers of an `end` summary: [label, JSON key, value, digits]. Missing: skipped. */
export function keyNumbers(summary, lastScore = {}) {
  const s = summary && typeof summary === 'object' ? summary : {};
  const online = [s.score, s.online, s.counts, s.online_score].find((v) => v && typeof v === 'object') || {};
  const pick = (...keys) => {
    for (const k of keys) {
      for (const src of [s, online]) {
        if (src[k] !== undefined && src[k] !== null && typeof src[k] !== 'object') return [k, src[k]];
      }
    }
    return null;
  };
  const rows = [
    ['Player strikes (recognised)', pick('player_strikes', 'strikes'), 0],
    ['Strikes performed', pick('player_strikes_performed'), 0],
    ['Blocked fraction', pick('blocked_fraction', 'blocked_fraction_online'), 3],
    ['Blocks', pick('blocks'), 0],
    ['Hits taken', pick('hits_taken'), 0],
    ['Character attacks', pick('character_attacks', 'attacks'), 0],
    ['Hits landed', pick('hits_landed'), 0],
  ];
  const out = [];
  for (const [label, kv, digits] of rows) {
    if (kv) out.push([label, kv[0], kv[1], digits]);
  }
  if (!out.length && lastScore) {
    for (const [k, v] of Object.entries(lastScore)) out.push([k, k, v, 0]);
  }
  return out;
}

export class SummaryPanel {
  constructor() {
    this.root = $('summary');
    this.title = $('summary-title');
    this.keys = $('summary-keys');
    this.json = $('summary-json');
    const close = $('summary-close');
    if (close) close.addEventListener('click', () => this.hide());
  }

  show(msg, lastScore) {
    const summary = msg && typeof msg.summary === 'object' ? msg.summary : {};
    const reason = msg && msg.reason ? String(msg.reason) : '?';
    this.title.textContent = `Fight over (${reason})`;
    this.keys.textContent = '';
    for (const [label, key, value, digits] of keyNumbers(summary, lastScore)) {
      const row = document.createElement('div');
      row.className = 'key-row';
      row.dataset.key = key;
      const l = document.createElement('span');
      l.className = 'key-label';
      l.textContent = label;
      const code = document.createElement('code');
      code.textContent = key;
      l.appendChild(code);
      const v = document.createElement('span');
      v.className = 'key-value';
      v.textContent = typeof value === 'number' ? fmt(value, Number.isInteger(value) ? 0 : digits) : String(value);
      row.append(l, v);
      this.keys.appendChild(row);
    }
    this.json.textContent = JSON.stringify(summary, null, 2);
    this.root.hidden = false;
  }

  hide() {
    this.root.hidden = true;
  }
}
