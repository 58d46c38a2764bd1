// The hover rate measured on the rig (POST /calibrate/hover): the swimmer held where it is, its
// axial velocity at several rates, the fitted v(f), and the proposed presets, which the operator
// accepts into the coil settings (PUT /settings/coils) or discards. Nothing changes until then.
import { useEffect, useState } from "preact/hooks";

import { call } from "./api.js";
import { duration, num } from "./format.js";
import { html } from "./html.js";
import { act } from "./status.js";
import { notify, store, useStore } from "./store.js";

const PRESETS = ["f_down_hz", "f_hover_hz", "f_up_hz"];
const FINISHED = ["completed", "failed", "aborted", "interrupted"];

function Request({ can }) {
  const [speed, setSpeed] = useState(0.2);
  const [settle, setSettle] = useState(1.0);
  const [measure, setMeasure] = useState(2.0);
  const submit = async (event) => {
    event.preventDefault();
    const body = { speed_mm_s: Number(speed), settle_s: Number(settle), measure_s: Number(measure) };
    const reply = await act("POST", "/calibrate/hover", body);
    if (reply) store.set({ calibration: reply.id });
  };
  return html`<form onSubmit=${submit} data-testid="calibrate-hover-form">
    <fieldset disabled=${!can}>
      <label>f_down / f_up for ∓ (mm/s) <input type="number" step="any" min="0.001" max="10" name="speed_mm_s"
        value=${speed} onInput=${(e) => setSpeed(e.target.value)} /></label>
      <label>settle at each rate (s) <input type="number" step="any" min="0" name="settle_s"
        value=${settle} onInput=${(e) => setSettle(e.target.value)} /></label>
      <label>measure at each rate (s) <input type="number" step="any" min="0" name="measure_s"
        value=${measure} onInput=${(e) => setMeasure(e.target.value)} /></label>
      <button type="submit">Calibrate hover</button>
    </fieldset>
  </form>`;
}

function Proposal({ step, can, onDone }) {
  const [presets, setPresets] = useState(null);
  useEffect(() => {
    call("GET", "/settings/coils").then(setPresets, (error) => notify(error.message));
  }, []);
  const proposal = step.detail.proposal;
  const accept = async () => {
    const fresh = await call("GET", "/settings/coils");
    const picked = Object.fromEntries(PRESETS.map((k) => [k, Number(proposal[k].toFixed(3))]));
    if (await act("PUT", "/settings/coils", { ...fresh, ...picked })) {
      notify(`coil presets set: hover ${num(picked.f_hover_hz)} Hz`, "info");
      onDone();
    }
  };
  return html`<div data-testid="calibrate-hover-proposal">
    <table>
      <thead><tr><th>preset</th><th>now (Hz)</th><th>proposed (Hz)</th></tr></thead>
      <tbody>${PRESETS.map((k) => html`<tr><td>${k}</td><td>${presets ? num(presets[k]) : "…"}</td>
        <td data-testid=${`proposed-${k}`}>${num(proposal[k])}</td></tr>`)}</tbody>
    </table>
    <p>v(f): ${num(proposal.slope_mm_s_per_hz)} mm/s per Hz, scatter ${num(proposal.scatter_mm_s)} mm/s,
      from ${step.detail.points.length} rates</p>
    <div class="buttons">
      <button disabled=${!can} onClick=${accept}>Accept into the coil presets</button>
      <button onClick=${onDone}>Discard</button>
    </div>
  </div>`;
}

/** The calibration in progress (or just finished), followed by polling its campaign. */
function Progress({ id, can }) {
  const [record, setRecord] = useState(null);
  const done = () => store.set({ calibration: null });
  useEffect(() => {
    let timer;
    const load = async () => {
      try {
        const next = await call("GET", `/campaigns/${id}`);
        setRecord(next);
        if (FINISHED.includes(next.status)) return;
      } catch (error) {
        notify(error.message);
        return;
      }
      timer = setTimeout(load, 500);
    };
    load();
    return () => clearTimeout(timer);
  }, [id]);
  if (!record) return html`<p>queued…</p>`;
  if (!FINISHED.includes(record.status)) {
    return html`<p data-testid="calibrate-hover-progress" role="status">${record.status}:
      <progress max=${record.steps} value=${record.step}></progress> ${record.action || "waiting"},
      ${duration(record.elapsed_s)}</p>`;
  }
  const step = record.results.find((r) => r.action === "calibrate_hover");
  if (!step || step.outcome !== "done") {
    const why = step ? step.detail.reason || step.outcome : `the campaign ${record.status}`;
    return html`<div><p class="error" data-testid="calibrate-hover-failed" role="alert">no proposal: ${why}</p>
      <button onClick=${done}>Dismiss</button></div>`;
  }
  return html`<${Proposal} step=${step} can=${can} onDone=${done} />`;
}

export function HoverCalibration({ can }) {
  const id = useStore((s) => s.calibration);
  return html`<section class="settings calibrate" data-testid="calibrate-hover">
    <h2>Hover rate from the rig</h2>
    <p>Holds the swimmer where it is, measures its axial velocity at five rates about the hover
      preset, and proposes the presets; the rig stops when it is done.</p>
    ${id ? html`<${Progress} id=${id} can=${can} />` : html`<${Request} can=${can} />`}
  </section>`;
}
