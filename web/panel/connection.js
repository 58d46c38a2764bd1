// The server's live channels: one telemetry socket (reconnecting by itself, never two at once),
// the stale watch, and a once-a-second GET /state for what telemetry does not carry.
import { ApiError, call } from "./api.js";
import { store, telemetryBus } from "./store.js";

export const STALE_AFTER_MS = 1000;
const EVENTS_KEPT = 500;
const RECONNECT_MS = [250, 500, 1000, 2000];

/** A WebSocket that reopens after it closes, until `close()`; at most one open at a time. */
export class Channel {
  constructor(path, { binary = false, onMessage, onState = () => {} }) {
    this.path = path;
    this.binary = binary;
    this.onMessage = onMessage;
    this.onState = onState;
    this.socket = null;
    this.timer = null;
    this.failures = 0;
    this.wanted = false;
  }

  open() {
    this.wanted = true;
    if (this.socket || this.timer) return;
    const scheme = location.protocol === "https:" ? "wss" : "ws";
    const socket = new WebSocket(`${scheme}://${location.host}/api/v1/ws/${this.path}`);
    if (this.binary) socket.binaryType = "arraybuffer";
    this.socket = socket;
    this.onState("connecting");
    socket.onopen = () => {
      this.failures = 0;
      this.onState("connected");
    };
    socket.onmessage = (message) => this.onMessage(message.data);
    socket.onclose = () => {
      if (this.socket === socket) this.socket = null;
      this.onState("disconnected");
      if (this.wanted) {
        const delay = RECONNECT_MS[Math.min(this.failures++, RECONNECT_MS.length - 1)];
        this.timer = setTimeout(() => {
          this.timer = null;
          if (this.wanted) this.open();
        }, delay);
      }
    };
  }

  close() {
    this.wanted = false;
    clearTimeout(this.timer);
    this.timer = null;
    if (this.socket) this.socket.close();
    this.socket = null;
  }
}

let lastSnapshotAt = 0;

function receive(text) {
  const message = JSON.parse(text);
  if (message.type === "telemetry") {
    lastSnapshotAt = performance.now();
    store.set({ telemetry: message, stale: false });
  } else if (message.type === "event") {
    const events = store.state.events.slice(-(EVENTS_KEPT - 1));
    events.push(message);
    store.set({ events });
    if (message.kind === "mode" || message.kind === "setting" || message.kind === "lock_forced") {
      refreshState();
    }
  }
  telemetryBus.emit(message);
}

/** GET /state into the store. Without a valid token the telemetry socket waits for one. */
export async function refreshState() {
  try {
    const server = await call("GET", "/state");
    store.set({ server, needToken: false });
    if (!telemetry.wanted) telemetry.open();
  } catch (error) {
    if (error instanceof ApiError && error.status === 401) {
      telemetry.close();
      store.set({ needToken: true, connection: "disconnected" });
    }
  }
}

export const telemetry = new Channel("telemetry", {
  onMessage: receive,
  onState: (connection) => {
    store.set({ connection });
    if (connection === "connected") refreshState();
  },
});

/** Start the live channels: the socket, the stale watch, the state poll. */
export function connect() {
  setInterval(() => {
    const stale = performance.now() - lastSnapshotAt > STALE_AFTER_MS;
    if (stale !== store.state.stale) store.set({ stale });
  }, 200);
  refreshState();
  setInterval(refreshState, 1000);
}
