// Calibrations the rig runs as campaigns, each followed by polling its campaign until it
// proposes, and nothing changes until the operator accepts:
// - the hover rate (POST /calibrate/hover): the swimmer held where it is, its axial velocity at
//   several rates, the fitted v(f), the proposed presets (into PUT /settings/coils);
// - the transducer's best frequency (POST /calibrate/acoustic): Δv at each carrier frequency,
//   the frequency of the largest push (into PUT /settings/acoustic).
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

function HoverProposal({ step, can, onDone }) {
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

/** A calibration in progress (or just finished), followed by polling its campaign; `name`
 * is its testid's stem, `storeKey` where its campaign's id is kept. */
function Progress({ id, can, action, name, storeKey, Proposal }) {
  const [record, setRecord] = useState(null);
  const done = () => store.set({ [storeKey]: null });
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
    return html`<p data-testid=${`${name}-progress`} role="status">${record.status}:
      <progress max=${record.steps} value=${record.step}></progress> ${record.action || "waiting"},
      ${duration(record.elapsed_s)}</p>`;
  }
  const step = record.results.find((r) => r.action === action);
  if (!step || step.outcome !== "done") {
    const why = step ? step.detail.reason || step.outcome : `the campaign ${record.status}`;
    return html`<div><p class="error" data-testid=${`${name}-failed`} role="alert">no proposal: ${why}</p>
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
    ${id ? html`<${Progress} id=${id} can=${can} action="calibrate_hover" name="calibrate-hover"
      storeKey="calibration" Proposal=${HoverProposal} />` : html`<${Request} can=${can} />`}
  </section>`;
}

function ScanRequest({ can }) {
  const [frequencies, setFrequencies] = useState("");
  const [amplitude, setAmplitude] = useState("");
  const [settle, setSettle] = useState(1.0);
  const [measure, setMeasure] = useState(3.0);
  const submit = async (event) => {
    event.preventDefault();
    const body = { settle_s: Number(settle), measure_s: Number(measure) };
    if (amplitude !== "") body.amplitude_vpp = Number(amplitude);
    const listed = frequencies.split(",").map((f) => f.trim()).filter(Boolean);
    body.frequencies_hz = listed.map((f) => Number(f) * 1e6);
    const reply = await act("POST", "/calibrate/acoustic", body);
    if (reply) store.set({ scan: reply.id });
  };
  return html`<form onSubmit=${submit} data-testid="scan-acoustic-form">
    <fieldset disabled=${!can}>
      <label>frequencies (MHz, comma-separated; empty: the band in 0.5 MHz steps) <input type="text"
        name="scan_frequencies_mhz" value=${frequencies} onInput=${(e) => setFrequencies(e.target.value)} /></label>
      <label>drive at the generator (Vpp, empty: the acoustic settings') <input type="number" step="any" min="0"
        name="scan_amplitude_vpp" value=${amplitude} onInput=${(e) => setAmplitude(e.target.value)} /></label>
      <label>settle before each window (s) <input type="number" step="any" min="0" name="scan_settle_s"
        value=${settle} onInput=${(e) => setSettle(e.target.value)} /></label>
      <label>measure each window (s) <input type="number" step="any" min="2.5" name="scan_measure_s"
        value=${measure} onInput=${(e) => setMeasure(e.target.value)} /></label>
      <button type="submit">Scan the transducer</button>
    </fieldset>
  </form>`;
}

function ScanProposal({ step, can, onDone }) {
  const proposal = step.detail.proposal;
  const [low, high] = proposal.frequency_interval_hz;
  const accept = async () => {
    const fresh = await call("GET", "/settings/acoustic");
    if (await act("PUT", "/settings/acoustic", { ...fresh, frequency_hz: proposal.frequency_hz })) {
      notify(`acoustic frequency set: ${num(proposal.frequency_hz / 1e6)} MHz`, "info");
      onDone();
    }
  };
  return html`<div data-testid="scan-acoustic-proposal">
    <table>
      <thead><tr><th>frequency (MHz)</th><th>Δv (mm/s)</th><th>± 95 % (mm/s)</th></tr></thead>
      <tbody>${step.detail.points.map((p) => html`<tr class=${p.frequency_hz === proposal.frequency_hz ? "best" : ""}>
        <td>${num(p.frequency_hz / 1e6)}</td><td>${num(p.delta_v_mm_s, 3)}</td><td>${num(p.delta_v_ci95_mm_s, 2)}</td></tr>`)}</tbody>
    </table>
    <p>largest push at <strong data-testid="proposed-frequency_mhz">${num(proposal.frequency_hz / 1e6)}</strong> MHz:
      Δv ${num(proposal.delta_v_mm_s, 3)} ± ${num(proposal.delta_v_ci95_mm_s, 2)} mm/s ${low === high
        ? "(no other frequency comes within its interval)"
        : `(not told apart from ${num(low / 1e6)}–${num(high / 1e6)} MHz)`}</p>
    <div class="buttons">
      <button disabled=${!can} onClick=${accept}>Accept into the acoustic settings</button>
      <button onClick=${onDone}>Discard</button>
    </div>
  </div>`;
}

export function AcousticScan({ can }) {
  const id = useStore((s) => s.scan);
  return html`<section class="settings calibrate" data-testid="scan-acoustic">
    <h2>Transducer frequency from the rig</h2>
    <p>Holds the swimmer where it is and, at each frequency of the transducer's band, measures its
      axial velocity with the transducer off and on at one drive; proposes the frequency of the
      largest push. Every frequency is checked against the limits first.</p>
    ${id ? html`<${Progress} id=${id} can=${can} action="scan_acoustic" name="scan-acoustic"
      storeKey="scan" Proposal=${ScanProposal} />` : html`<${ScanRequest} can=${can} />`}
  </section>`;
}
