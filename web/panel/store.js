// The panel's shared state: what the server last said, the connection, the operator's notices.
// Components read slices of it with useStore(); per-frame consumers (video, plots) listen to
// the telemetry bus instead, so a frame never re-renders the page.
import { useEffect, useReducer, useRef } from "preact/hooks";

const listeners = new Set();

export const store = {
  state: {
    connection: "connecting", // of the telemetry socket: connecting | connected | disconnected
    stale: true, // no snapshot for STALE_AFTER_MS
    telemetry: null, // the latest snapshot message
    server: null, // the latest GET /state
    needToken: false,
    notices: [], // refusals and failures, each until dismissed
    events: [], // the live event log, newest last
    target: null, // the INITIALIZE target being edited, [x, y, z] mm
    path: null, // FOLLOW's path being edited: {waypoints: [{position_mm, threshold_mm, dwell_s}], speed_mm_s, timeout_s}
    calibration: null, // the id of the hover calibration's campaign, until accepted or discarded
    scan: null, // the id of the transducer frequency scan's campaign, likewise
    learn: null, // "Learn this swimmer": {picking}, {busy}, or {proposal} until applied or discarded
  },
  set(patch) {
    Object.assign(this.state, patch);
    for (const listener of listeners) listener();
  },
};

const same = (a, b) => a === b || JSON.stringify(a) === JSON.stringify(b);

/** The slice `select` picks, re-rendering the component only when that slice changes. */
export function useStore(select) {
  const [, rerender] = useReducer((n) => n + 1, 0);
  const selected = select(store.state);
  const last = useRef(selected);
  last.current = selected;
  useEffect(() => {
    const listener = () => {
      if (!same(select(store.state), last.current)) rerender();
    };
    listeners.add(listener);
    return () => listeners.delete(listener);
  }, []);
  return selected;
}

let noticeId = 0;

/** A message that stays on screen until the operator dismisses it. */
export function notify(text, kind = "error") {
  store.set({ notices: [...store.state.notices, { id: ++noticeId, text, kind }] });
}

export function dismiss(id) {
  store.set({ notices: store.state.notices.filter((n) => n.id !== id) });
}

// Every telemetry and event message, as it arrives.
const bus = new Set();
export const telemetryBus = {
  listen(fn) {
    bus.add(fn);
    return () => bus.delete(fn);
  },
  emit(message) {
    for (const fn of bus) fn(message);
  },
};

// Counters for the bench (frames drawn, plot redraws) and the tests.
export const stats = { videoFrames: 0, plotRedraws: 0 };
