// The vision's filters learned from the swimmer (POST /vision/learn): the operator presses
// "Learn this swimmer" and clicks it in either view; its outline in both views is drawn over
// the video with the axes and area measured, and the operator applies the filters
// (PUT /settings/vision, checked like any setting) or discards them. Nothing changes until then.
import { call } from "./api.js";
import { num } from "./format.js";
import { html } from "./html.js";
import { act } from "./status.js";
import { notify, store, useStore } from "./store.js";

const FILTERS = ["minor_axis_px", "major_axis_px", "ref_area_px"];

/** The click that picks the swimmer (column, row of the whole image). */
export async function learnAt(atPx) {
  store.set({ learn: { picking: false, busy: true } });
  const reply = await act("POST", "/vision/learn", { at_px: atPx.map((v) => Math.max(0, Math.round(v))) });
  store.set({ learn: reply ? { proposal: reply } : null });
}

async function apply(proposal) {
  try {
    const now = await call("GET", "/settings/vision");
    const learned = Object.fromEntries(FILTERS.map((k) => [k, proposal.vision[k]]));
    if (await act("PUT", "/settings/vision", { ...now, ...learned })) {
      notify(`vision filters learned from frame ${proposal.frame} applied`, "info");
      store.set({ learn: null });
    }
  } catch (error) {
    notify(error.message);
  }
}

const range = ([low, high]) => `${num(low)}–${num(high)}`;

export function LearnSwimmer({ can }) {
  const learn = useStore((s) => s.learn);
  if (!learn) {
    return html`<section class="learn" data-testid="learn-swimmer">
      <button disabled=${!can} onClick=${() => store.set({ learn: { picking: true } })}
        title="Then click the swimmer in either view">Learn this swimmer</button>
    </section>`;
  }
  if (learn.picking || learn.busy) {
    return html`<section class="learn" data-testid="learn-swimmer">
      <p role="status">${learn.busy ? "learning…" : "click the swimmer in either view"}</p>
      <button onClick=${() => store.set({ learn: null })}>Cancel</button>
    </section>`;
  }
  const { proposal } = learn;
  return html`<section class="learn" data-testid="learn-proposal">
    <h3>Learned from frame ${proposal.frame} (outlined over the video)</h3>
    <table>
      <thead><tr><th>view</th><th>area (px)</th><th>major axis (px)</th><th>minor axis (px)</th></tr></thead>
      <tbody>${proposal.seen.map((s) => html`<tr><td>${s.view}</td><td>${num(s.area_px)}</td>
        <td>${num(s.major_axis_px)}</td><td>${num(s.minor_axis_px)}</td></tr>`)}</tbody>
    </table>
    <p data-testid="learned-filters">filters: minor axis ${range(proposal.vision.minor_axis_px)} px,
      major axis ${range(proposal.vision.major_axis_px)} px, area ${num(proposal.vision.ref_area_px)} px</p>
    <div class="buttons">
      <button disabled=${!can} onClick=${() => apply(proposal)}>Apply to the vision</button>
      <button onClick=${() => store.set({ learn: null })}>Discard</button>
    </div>
  </section>`;
}

/** The learned outline over the video, while it is proposed. */
export function drawLearned(ctx) {
  const learn = store.state.learn;
  if (!learn || !learn.proposal) return;
  ctx.strokeStyle = "#0891b2";
  ctx.lineWidth = 1.5;
  for (const seen of learn.proposal.seen) {
    for (const piece of seen.outline_px) {
      ctx.beginPath();
      piece.forEach(([c, r], k) => (k ? ctx.lineTo(c + 0.5, r + 0.5) : ctx.moveTo(c + 0.5, r + 0.5)));
      ctx.closePath();
      ctx.stroke();
    }
  }
}
