// Campaigns: submit a TOML or JSON file (upload or paste), the queue with its progress,
// pause / resume / abort, and the history with each step's outcome.
import { useEffect, useState } from "preact/hooks";

import { dateTime, duration } from "./format.js";
import { html } from "./html.js";
import { act } from "./status.js";
import { notify, useStore } from "./store.js";
import { call } from "./api.js";

const ACTIVE = ["queued", "running", "paused"];
const HISTORY_SHOWN = 20; // the newest finished campaigns; GET /campaigns pages through the rest

function Submit({ can, onSubmitted }) {
  const [text, setText] = useState("");
  const [format, setFormat] = useState("toml");
  const upload = async (event) => {
    const file = event.target.files[0];
    if (!file) return;
    setText(await file.text());
    setFormat(file.name.toLowerCase().endsWith(".json") ? "json" : "toml");
  };
  const submit = async (event) => {
    event.preventDefault();
    const reply = await act("POST", "/campaigns/text", { text, format });
    if (reply) {
      notify(`campaign ${reply.id} queued`, "info");
      onSubmitted();
    }
  };
  return html`<form class="submit" onSubmit=${submit} data-testid="campaign-submit">
    <h2>Submit a campaign</h2>
    <fieldset disabled=${!can}>
      <label>file (.toml or .json) <input type="file" accept=".toml,.json" name="campaign_file" onChange=${upload} /></label>
      <label>format <select name="format" value=${format} onChange=${(e) => setFormat(e.target.value)}>
        <option value="toml">TOML</option><option value="json">JSON</option></select></label>
      <textarea name="campaign_text" rows="12" placeholder="…or paste the campaign here" value=${text}
        onInput=${(e) => setText(e.target.value)}></textarea>
      <button type="submit" disabled=${!text.trim()}>Submit</button>
    </fieldset>
  </form>`;
}

function outcomes(counts) {
  return Object.entries(counts).map(([k, v]) => `${v} ${k}`).join(", ") || "—";
}

// The queue (oldest first, as it runs) and the newest finished campaigns, from one page of
// the newest (two requests could disagree: one campaign in both, as it ends). At most 21
// wait or run, all of them newer than anything finished but what was aborted in the queue.
async function fetchCampaigns() {
  const page = await call("GET", "/campaigns?limit=200");
  const queue = page.campaigns.filter((c) => ACTIVE.includes(c.status)).reverse();
  const finished = page.campaigns.filter((c) => !ACTIVE.includes(c.status));
  return { queue, history: finished.slice(0, HISTORY_SHOWN), finished: page.total - queue.length };
}

export function CampaignsPage() {
  const [campaigns, setCampaigns] = useState(null);
  // queueing and steering campaigns is control: the lock holder's
  const controlling = useStore((s) => Boolean(s.server && s.server.lock && s.server.lock.yours));
  const load = () => fetchCampaigns().then(setCampaigns, (error) => notify(error.message));
  useEffect(() => {
    load();
    const timer = setInterval(load, 1000);
    return () => clearInterval(timer);
  }, []);
  const control = async (id, action) => {
    if (action === "abort" && !confirm(`Abort campaign ${id}? The rig stops.`)) return;
    await act("POST", `/campaigns/${id}/${action}`);
    load();
  };
  const clear = async () => {
    if (!confirm("Abort every campaign still waiting in the queue?")) return;
    await act("DELETE", "/campaigns");
    load();
  };
  const { queue, history, finished } = campaigns || { queue: [], history: [], finished: 0 };
  return html`<div class="campaigns">
    ${!controlling && html`<p class="readonly">read-only: take the lock to submit or steer campaigns</p>`}
    <${Submit} can=${controlling} onSubmitted=${load} />
    <section><h2>Queue <button disabled=${!controlling || !queue.length} onClick=${clear}>Clear queue…</button></h2>
      ${queue.length ? html`<table data-testid="campaign-queue">
        <thead><tr><th>campaign</th><th>name</th><th>status</th><th>progress</th><th>now</th><th>elapsed</th><th></th></tr></thead>
        <tbody>${queue.map((c) => html`<tr data-campaign=${c.id}>
          <td>${c.id}</td><td>${c.name}</td><td class=${`status-${c.status}`}>${c.status}</td>
          <td><progress max=${c.steps} value=${c.step}></progress> step ${Math.min(c.step + 1, c.steps)} of ${c.steps}</td>
          <td>${c.action || "—"}</td><td>${duration(c.elapsed_s)}</td>
          <td>
            <button disabled=${!controlling || c.status === "paused"} onClick=${() => control(c.id, "pause")}>Pause</button>
            <button disabled=${!controlling || c.status !== "paused"} onClick=${() => control(c.id, "resume")}>Resume</button>
            <button disabled=${!controlling} onClick=${() => control(c.id, "abort")}>Abort…</button>
          </td></tr>`)}</tbody></table>`
      : html`<p>Nothing queued.</p>`}
    </section>
    <section><h2>History${finished > history.length ? ` (the newest ${history.length} of ${finished})` : ""}</h2>
      ${history.length ? html`<table data-testid="campaign-history">
        <thead><tr><th>campaign</th><th>name</th><th>submitted</th><th>status</th><th>steps</th><th>outcomes</th><th>runs</th></tr></thead>
        <tbody>${history.map((c) => html`<tr data-campaign=${c.id}>
          <td>${c.id}</td><td>${c.name}</td><td>${dateTime(c.submitted_at)}</td>
          <td class=${`status-${c.status}`}>${c.status}</td><td>${c.step} of ${c.steps}</td>
          <td>${outcomes(c.outcomes)}</td>
          <td>${c.run_count ? html`<a href="#/runs">${c.run_count}</a>` : "—"}</td></tr>`)}</tbody></table>`
      : html`<p>No finished campaigns.</p>`}
    </section>
  </div>`;
}
