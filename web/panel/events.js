// The event log: live, each event with the frame at which it took effect, filterable by kind.
import { useState } from "preact/hooks";

import { num } from "./format.js";
import { html } from "./html.js";
import { useStore } from "./store.js";

const SHOWN = 200;

export function detailText(detail) {
  return Object.entries(detail || {})
    .map(([k, v]) => `${k}: ${typeof v === "number" ? num(v, 6) : typeof v === "object" && v !== null ? JSON.stringify(v) : v}`)
    .join(", ");
}

export function EventTable({ events, testid = "events" }) {
  const [kind, setKind] = useState("");
  const kinds = [...new Set(events.map((e) => e.kind))].sort();
  const shown = events.filter((e) => !kind || e.kind === kind).slice(-SHOWN).reverse();
  return html`<div class="event-table">
    <label>kind <select data-testid=${`${testid}-filter`} value=${kind} onChange=${(e) => setKind(e.target.value)}>
      <option value="">all</option>
      ${kinds.map((k) => html`<option value=${k}>${k}</option>`)}
    </select></label>
    <table data-testid=${testid}>
      <thead><tr><th>frame</th><th>time (s)</th><th>kind</th><th>detail</th></tr></thead>
      <tbody>${shown.map((e) => html`<tr class=${`event-${e.kind}`}>
        <td>${e.frame}</td><td>${num(e.time_s, 5)}</td><td>${e.kind}</td><td>${detailText(e.detail)}</td>
      </tr>`)}</tbody>
    </table>
  </div>`;
}

export function EventLog() {
  const events = useStore((s) => s.events);
  return html`<section class="events"><h2>Events (live, newest first)</h2>
    <${EventTable} events=${events} /></section>`;
}
