// The live page: video with its overlay, the mode controls, the plots and the event log.
import { useState } from "preact/hooks";

import { EventLog } from "./events.js";
import { html } from "./html.js";
import { JogPad } from "./jog.js";
import { LearnSwimmer } from "./learn.js";
import { LiveNumbers } from "./numbers.js";
import { PathEditor } from "./path.js";
import { LivePlots } from "./plots.js";
import { act } from "./status.js";
import { store, useStore } from "./store.js";
import { Video } from "./video.js";
import { centre } from "./view.js";

// Each control's transition (the names of GET /state's `allowed`) and its endpoint.
const CONTROLS = [
  ["start", "START (hover)", "/start"],
  ["acoustic_on", "ACOUSTIC on", "/acoustic/on"],
  ["acoustic_off", "ACOUSTIC off", "/acoustic/off"],
  ["stop", "STOP", "/stop"],
  ["reset", "RESET fault", "/reset"],
];

/** Whether this panel may control now, and if not, why. */
export function useControl() {
  return useStore((s) => {
    const server = s.server;
    if (s.connection !== "connected" || s.stale) return { can: false, why: "not connected" };
    if (!server) return { can: false, why: "waiting for the server" };
    if (server.caller.role !== "operator") return { can: false, why: "read-only: observer token" };
    if (!server.lock || !server.lock.yours) return { can: false, why: "read-only: take the lock to operate" };
    return { can: true, why: "", campaign: server.active_campaign };
  });
}

function TargetForm({ can, allowed }) {
  const target = useStore((s) => s.target || (s.server ? centre(s.server.view) : [0, 0, 0]));
  const [threshold, setThreshold] = useState(0.1);
  const [timeout, setTimeout_] = useState(60);
  const setAxis = (k, value) => {
    const next = [...target];
    next[k] = value;
    store.set({ target: next });
  };
  const submit = (event) => {
    event.preventDefault();
    act("POST", "/initialize", {
      target_mm: target.map(Number),
      threshold_mm: Number(threshold),
      timeout_s: Number(timeout),
    });
  };
  return html`<form class="initialize" onSubmit=${submit} data-testid="initialize-form">
    <fieldset disabled=${!can}>
      <legend>INITIALIZE: steer to a target (click either view to set it)</legend>
      ${["x", "y", "z"].map((axis, k) => html`<label>${axis} (mm)
        <input type="number" step="any" name=${`target_${axis}_mm`} value=${target[k]}
          onInput=${(e) => setAxis(k, e.target.value)} /></label>`)}
      <label>threshold (mm) <input type="number" step="any" min="0" name="threshold_mm"
        value=${threshold} onInput=${(e) => setThreshold(e.target.value)} /></label>
      <label>timeout (s) <input type="number" step="any" min="0" name="timeout_s"
        value=${timeout} onInput=${(e) => setTimeout_(e.target.value)} /></label>
      <button type="submit" disabled=${!allowed.includes("initialize")}>INITIALIZE</button>
    </fieldset>
  </form>`;
}

function ModeControls() {
  const control = useControl();
  const allowed = useStore((s) => (s.telemetry ? s.telemetry.allowed : s.server ? s.server.allowed : []));
  const recording = useStore((s) => Boolean(s.server && s.server.active_run));
  const manual = control.can && !control.campaign;
  const press = (transition, path) => {
    if (transition === "stop" && recording && !confirm("A run is recording. Stop it and end the run?")) return;
    act("POST", path);
  };
  return html`<section class="controls" data-testid="controls">
    <h2>Mode</h2>
    ${!control.can && html`<p class="readonly" data-testid="readonly">${control.why}</p>`}
    ${control.campaign && html`<p class="readonly">campaign ${control.campaign} is running: pause or abort it first</p>`}
    <${TargetForm} can=${manual} allowed=${allowed} />
    <${PathEditor} can=${manual} allowed=${allowed} />
    <div class="buttons">
      ${CONTROLS.map(([transition, label, path]) => html`<button data-testid=${`control-${transition}`}
        disabled=${!(transition === "stop" ? control.can : manual) || !allowed.includes(transition)}
        onClick=${() => press(transition, path)}>${label}</button>`)}
    </div>
    <${JogPad} can=${manual} allowed=${allowed} />
    <${LiveNumbers} />
    <${LearnSwimmer} can=${control.can} />
  </section>`;
}

export function LivePage() {
  return html`<div class="live">
    <${Video} />
    <div class="side">
      <${ModeControls} />
      <${EventLog} />
    </div>
    <${LivePlots} />
  </div>`;
}
