// JOG with a dead-man: the field's tilt and rate set by hand, resent every 100 ms while a key
// (on the focused pad) or a game controller's right trigger is held. Letting go sends START
// (hover where it is); so does the pad losing focus or the tab being hidden or closed. A lost
// connection stops the resending, and the rig returns to START by itself 250 ms later.
//
// Keys: ←/→ lean the axis toward −y/+y, ↑/↓ toward +z/−z, PageUp / PageDown rise (f_up) and
// sink (f_down); with no page key the rate is f_hover. Game controller (standard mapping): the
// right trigger is the dead-man, the left stick leans the axis (x → y, up → +z), the right
// stick's vertical sets the rate between f_down (down) and f_up (up).
import { useEffect, useRef, useState } from "preact/hooks";

import { call } from "./api.js";
import { num } from "./format.js";
import { html } from "./html.js";
import { notify } from "./store.js";

export const RESEND_MS = 100;
const KEYS = ["ArrowLeft", "ArrowRight", "ArrowUp", "ArrowDown", "PageUp", "PageDown"];
const TRIGGER = 7; // the standard mapping's right trigger
const DEAD_ZONE = 0.15;

/** The command for leaning (dy, dz) of unit length at most and rate factor u in [−1, 1]. */
export function jogCommand(limits, dy, dz, u) {
  const { drive, maxTiltDeg } = limits;
  const lean = Math.min(1, Math.hypot(dy, dz));
  const scale = lean > 0 ? (Math.tan((maxTiltDeg * Math.PI) / 180) * lean) / Math.hypot(dy, dz) : 0;
  const deg = (t) => (Math.atan(t) * 180) / Math.PI;
  const rate = u >= 0 ? drive.f_hover_hz + u * (drive.f_up_hz - drive.f_hover_hz)
    : drive.f_hover_hz - u * (drive.f_down_hz - drive.f_hover_hz);
  // a hair inside the maximum: the rig refuses what leans beyond it
  return { rate_hz: rate, tilt_y_deg: 0.999 * deg(scale * dy), tilt_z_deg: 0.999 * deg(scale * dz) };
}

function fromKeys(held) {
  const dy = (held.has("ArrowRight") ? 1 : 0) - (held.has("ArrowLeft") ? 1 : 0);
  const dz = (held.has("ArrowUp") ? 1 : 0) - (held.has("ArrowDown") ? 1 : 0);
  const u = (held.has("PageUp") ? 1 : 0) - (held.has("PageDown") ? 1 : 0);
  return [dy, dz, u];
}

function fromGamepad(pad) {
  const axis = (k) => (Math.abs(pad.axes[k] || 0) > DEAD_ZONE ? pad.axes[k] : 0);
  return [axis(0), -axis(1), -axis(3)];
}

function firstPad() {
  const pads = navigator.getGamepads ? Array.from(navigator.getGamepads()) : [];
  return pads.find((p) => p && p.connected) || null;
}

export function JogPad({ can, allowed }) {
  const [limits, setLimits] = useState(null);
  const [sending, setSending] = useState(null); // the command being resent, or null
  const held = useRef(new Set());
  const jogging = useRef(false);
  const press = useRef(0); // this press's number (its start, in ms): the rig refuses late copies
  const inFlight = useRef(false); // never two jogs in flight: a late one cannot follow a release
  const limitsRef = useRef(null);
  limitsRef.current = limits;

  // the presets and the maximum tilt, read again whenever the pad takes focus (they may change)
  const load = async () => {
    try {
      const [drive, control] = await Promise.all([call("GET", "/settings/coils"), call("GET", "/settings/control")]);
      setLimits({ drive, maxTiltDeg: control.max_tilt_deg });
    } catch (error) {
      notify(error.message);
    }
  };

  const release = () => {
    held.current.clear();
    if (!jogging.current) return;
    jogging.current = false;
    setSending(null);
    // hover where it is, at once; 409: the rig had already gone back to START by itself
    call("POST", "/start").catch((error) => error.status !== 409 && notify(error.message));
  };

  useEffect(() => {
    if (!can) return undefined;
    load();
    let padHeld = false;
    const tick = () => {
      const lim = limitsRef.current;
      if (!lim) return;
      const pad = firstPad();
      let axes = null;
      if (pad && pad.buttons[TRIGGER] && pad.buttons[TRIGGER].pressed) {
        padHeld = true;
        axes = fromGamepad(pad);
      } else if (padHeld) {
        padHeld = false;
        release();
      }
      if (!axes && held.current.size) axes = fromKeys(held.current);
      if (!axes || inFlight.current) return;
      if (!jogging.current) press.current = Math.max(Date.now(), press.current + 1);
      const command = { ...jogCommand(lim, ...axes), press: press.current };
      jogging.current = true;
      setSending(command);
      inFlight.current = true;
      call("POST", "/jog", command).then(
        () => { inFlight.current = false; },
        (error) => {
          inFlight.current = false;
          jogging.current = false;
          held.current.clear();
          setSending(null);
          notify(error.message);
        },
      );
    };
    const timer = setInterval(tick, RESEND_MS);
    const hidden = () => document.hidden && release();
    document.addEventListener("visibilitychange", hidden);
    addEventListener("pagehide", release);
    return () => {
      clearInterval(timer);
      document.removeEventListener("visibilitychange", hidden);
      removeEventListener("pagehide", release);
      release();
    };
  }, [can]);

  const keyDown = (event) => {
    if (!KEYS.includes(event.key)) return;
    event.preventDefault(); // the arrows and page keys would scroll the page
    held.current.add(event.key);
  };
  const keyUp = (event) => {
    if (!KEYS.includes(event.key)) return;
    event.preventDefault();
    held.current.delete(event.key);
    if (!held.current.size) release();
  };
  const enabled = (can && allowed.includes("jog")) || sending !== null;
  return html`<section class="jog" data-testid="jog">
    <h3>JOG (hold to steer by hand)</h3>
    <div class=${`jog-pad ${sending ? "active" : ""}`} tabindex=${enabled ? 0 : -1} data-testid="jog-pad"
      role="application" aria-label="jog pad: hold arrow keys to lean, page keys to rise or sink"
      aria-disabled=${!enabled} onKeyDown=${enabled ? keyDown : undefined} onKeyUp=${keyUp} onBlur=${release}
      onFocus=${load}>
      ${enabled ? html`<p>Click here, then hold ←/→ (y), ↑/↓ (z), PageUp/PageDown (rise/sink); or hold a game
        controller's right trigger and use its sticks. Let go to hover.</p>`
        : html`<p class="muted">${can ? "not from this mode" : "take the lock to jog"}</p>`}
      <p data-testid="jog-state" role="status">${sending
        ? `jogging: ${num(sending.rate_hz, 3)} Hz, lean y ${num(sending.tilt_y_deg, 3)}°, z ${num(sending.tilt_z_deg, 3)}°`
        : "released"}</p>
    </div>
  </section>`;
}
