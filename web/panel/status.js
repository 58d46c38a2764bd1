// The strip that is always on screen: mode, fault, lock, run, campaign, connection, E-STOP;
// and the notices, which stay until dismissed.
import { call } from "./api.js";
import { refreshState } from "./connection.js";
import { clock } from "./format.js";
import { html } from "./html.js";
import { dismiss, notify, useStore } from "./store.js";

/** Run an API call for a button; a refusal becomes a notice that stays until dismissed. */
export async function act(method, path, body) {
  try {
    const reply = await call(method, path, body);
    refreshState();
    return reply;
  } catch (error) {
    notify(error.message);
    return undefined;
  }
}

async function emergencyStop() {
  await act("POST", "/estop");
}

async function takeLock(force) {
  if (force && !confirm("Take the lock from its holder? This is recorded in the event log.")) return;
  await act("POST", "/lock", { force, holder: "panel" });
}

function Lock({ server }) {
  const lock = server && server.lock;
  const operator = server && server.caller && server.caller.role === "operator";
  if (!lock) {
    return html`<span class="lock" data-testid="lock">lock free
      <button onClick=${() => takeLock(false)} disabled=${!operator}>Take lock</button></span>`;
  }
  const since = `since ${clock(lock.since_s)}`;
  if (lock.yours) {
    return html`<span class="lock yours" data-testid="lock">lock: you (${lock.holder}) ${since}
      <button onClick=${() => act("DELETE", "/lock")}>Release</button></span>`;
  }
  return html`<span class="lock other" data-testid="lock">lock: ${lock.holder} ${since}
    <button onClick=${() => takeLock(true)} disabled=${!operator}>Force take…</button></span>`;
}

export function StatusStrip() {
  const s = useStore((st) => ({
    connection: st.connection,
    stale: st.stale,
    mode: st.telemetry ? st.telemetry.mode : st.server ? st.server.mode : "—",
    fault: st.telemetry ? st.telemetry.fault : st.server ? st.server.fault : null,
    server: st.server,
  }));
  const run = s.server && s.server.active_run;
  const campaign = s.server && s.server.active_campaign;
  const role = s.server && s.server.caller ? s.server.caller.role : "—";
  const link = s.connection === "connected" ? (s.stale ? "stale" : "live") : s.connection;
  return html`<header class=${`strip ${s.stale ? "stale" : ""}`} data-testid="strip">
    <span class=${`mode mode-${s.mode}`} data-testid="mode">${s.mode}</span>
    ${s.fault && html`<span class="fault" data-testid="fault">fault: ${s.fault}</span>`}
    ${s.server && s.server.read_only && html`<span class="fault" data-testid="read-only"
      title=${s.server.read_only}>read-only: data disk full</span>`}
    ${s.server && s.server.safety && s.server.safety.waivers.length > 0 && html`<span
      class="fault" data-testid="safety-waived" title=${s.server.safety.waivers.join("\n")}>
      safety waived: ${s.server.safety.waivers.join("; ")}</span>`}
    <${Lock} server=${s.server} />
    <span data-testid="run">run: ${run ? html`<a href=${`#/runs/${run}`}>${run}</a>` : "none"}</span>
    <span data-testid="campaign">campaign: ${campaign ? html`<a href="#/campaigns">${campaign}</a>` : "none"}</span>
    <span class="role">as ${role}</span>
    <span class=${`link link-${link}`} data-testid="connection">${link}</span>
    <button class="estop" data-testid="estop" accesskey="e"
      title=${role === "observer"
        ? "E-STOP is for operators: an observer watches (an operator, the shell's helixlab estop or the hardware stop the rig)"
        : "Emergency stop (Alt+E): outputs off, now"}
      onClick=${emergencyStop} disabled=${role === "observer"}>E-STOP</button>
  </header>`;
}

export function Notices() {
  const notices = useStore((st) => st.notices);
  if (!notices.length) return null;
  return html`<section class="notices" aria-live="assertive">
    ${notices.map((n) => html`<div class=${`notice ${n.kind}`} role="alert" data-testid="notice">
      <span>${n.text}</span>
      <button aria-label="Dismiss" onClick=${() => dismiss(n.id)}>Dismiss</button>
    </div>`)}
  </section>`;
}

