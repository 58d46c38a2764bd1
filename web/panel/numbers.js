// The experiment's numbers live (telemetry's `live`, once a second, from the rig): in START and
// ACOUSTIC the axial velocity of the last seconds with its 95 % interval; in ACOUSTIC the Δv
// since it was switched on, the force it implies and the twin's prediction. The report's
// estimators, on the frames so far.
import { num } from "./format.js";
import { html } from "./html.js";
import { useStore } from "./store.js";

const MICRO = 1e6; // forces in µN

function plusMinus(value, ci, scale = 1) {
  if (value === null || value === undefined) return "—";
  return `${num(value * scale, 3)} ± ${num(ci * scale, 2)}`;
}

export function LiveNumbers() {
  const live = useStore((s) => (s.telemetry && s.telemetry.live) || {});
  if (!live.mode) return null;
  const v = live.velocity;
  const a = live.acoustic;
  return html`<section class="numbers" data-testid="live-numbers">
    <h3>Live (${live.mode}, every second)</h3>
    <dl class="facts">
      <dt>axial velocity, last ${num(live.window_s, 2)} s (mm/s)</dt>
      <dd data-testid="live-velocity">${v.mean_mm_s === null ? `— (${v.why_not})` : plusMinus(v.mean_mm_s, v.ci95_mm_s)}</dd>
      ${a && html`
        <dt>Δv since ACOUSTIC on, ${num(a.since_s, 3)} s ago (mm/s)</dt>
        <dd data-testid="live-delta-v">${plusMinus(a.delta_v_mm_s, a.delta_v_ci95_mm_s)}</dd>
        <dt>force it implies (µN)</dt>
        <dd data-testid="live-force">${plusMinus(a.force_measured_n, a.force_measured_ci95_n, MICRO)}</dd>
        <dt>twin's prediction (µN)</dt>
        <dd data-testid="live-force-predicted">${num(a.force_predicted_n === null ? null : a.force_predicted_n * MICRO, 3)}</dd>`}
    </dl>
  </section>`;
}
