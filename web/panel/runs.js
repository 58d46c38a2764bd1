// Runs: the list, and a run's page with its events, its telemetry plotted, every file and its report.
import uPlot from "uplot";
import { useEffect, useRef, useState } from "preact/hooks";

import { API, call } from "./api.js";
import { dateTime, duration, num } from "./format.js";
import { EventTable } from "./events.js";
import { html } from "./html.js";
import { notify } from "./store.js";

const PLOTTED_ROWS = 20000; // longer runs are decimated for the plot

function seconds(run) {
  if (!run.started_at) return null;
  const end = run.ended_at ? new Date(run.ended_at) : new Date();
  return (end - new Date(run.started_at)) / 1000;
}

export function RunsPage() {
  const [runs, setRuns] = useState(null);
  useEffect(() => {
    const load = () => call("GET", "/runs").then(setRuns, (error) => notify(error.message));
    load();
    const timer = setInterval(load, 2000);
    return () => clearInterval(timer);
  }, []);
  if (!runs) return html`<p>loading runs…</p>`;
  if (!runs.length) return html`<p>No runs yet. A run starts when INITIALIZE reaches its target.</p>`;
  return html`<section class="runs"><h2>Runs (newest first)</h2>
    <table data-testid="runs">
      <thead><tr><th>run</th><th>started</th><th>duration</th><th>status</th><th>reason</th><th>campaign</th><th>frames</th></tr></thead>
      <tbody>${runs.map((r) => html`<tr>
        <td><a href=${`#/runs/${r.id}`}>${r.id}</a></td><td>${dateTime(r.started_at)}</td>
        <td>${r.status === "running" ? `${duration(seconds(r))} (running)` : duration(seconds(r))}</td>
        <td class=${`status-${r.status}`}>${r.status}</td><td>${r.reason || "—"}</td>
        <td>${r.campaign_id || "—"}</td><td>${r.frames}</td>
      </tr>`)}</tbody>
    </table></section>`;
}

function parseCsv(text) {
  const [head, ...rows] = text.trim().split("\n");
  const names = head.split(",");
  const columns = Object.fromEntries(names.map((n) => [n, []]));
  const step = Math.max(1, Math.ceil(rows.length / PLOTTED_ROWS));
  for (let i = 0; i < rows.length; i += step) {
    const cells = rows[i].split(",");
    if (cells.length !== names.length) continue; // a row cut by a kill
    names.forEach((n, k) => columns[n].push(cells[k] === "" ? null : Number(cells[k])));
  }
  return columns;
}

function TelemetryPlot({ columns }) {
  const box = useRef(null);
  useEffect(() => {
    const series = ["x", "y", "z"];
    const colours = ["#2563eb", "#16a34a", "#9333ea"];
    const plot = new uPlot({
      title: "position",
      width: Math.max(300, box.current.clientWidth),
      height: 220,
      scales: { x: { time: false } },
      series: [{ label: "time (s)" },
        ...series.map((a, k) => ({ label: `${a} (mm)`, stroke: colours[k] })),
        ...series.map((a, k) => ({ label: `target ${a} (mm)`, stroke: colours[k], dash: [6, 4] }))],
      axes: [{ label: "time (s)" }, { label: "position (mm)" }],
    }, [columns.time_s, ...series.map((a) => columns[`${a}_mm`]), ...series.map((a) => columns[`target_${a}_mm`])], box.current);
    return () => plot.destroy();
  }, [columns]);
  return html`<div ref=${box} data-testid="run-plot"></div>`;
}

/** A line of events.jsonl (frame, time_s, kind and the detail's fields) as the live log has it. */
function eventOf(line) {
  try {
    const { frame, time_s, kind, ...detail } = JSON.parse(line);
    return [{ frame, time_s, kind, detail }];
  } catch {
    return []; // a line cut by a kill
  }
}

/** The run's report (GET /runs/{id}/report): made on request, its windows' numbers here and
 * the whole of it (plots, every number) in report.html. */
function RunReport({ id, running }) {
  const [report, setReport] = useState(null);
  const [busy, setBusy] = useState(false);
  const make = async () => {
    setBusy(true);
    try {
      setReport(await call("GET", `/runs/${encodeURIComponent(id)}/report`));
    } catch (error) {
      notify(error.message);
    } finally {
      setBusy(false);
    }
  };
  const windows = report ? report.acoustic_windows : [];
  const missing = report ? windows.reduce((n, w) => n + w.not_computed.length, report.not_computed.length) : 0;
  const um = (v) => (v === null || v === undefined ? "—" : num(v * 1e3, 3));
  const nn = (v) => (v === null || v === undefined ? "—" : num(v * 1e9, 3));
  return html`<div data-testid="run-report">
    <button onClick=${make} disabled=${busy || running}>${busy ? "making the report…" : report ? "Make it again" : "Make the report"}</button>
    ${running && html` <span>(once the run has ended)</span>`}
    ${report && html`<p><a href=${report.html} target="_blank" rel="noopener">Open report.html</a>${" "}
      (plots, every number; ${missing} not computed, with why)</p>
      ${windows.length ? html`<table data-testid="report-windows">
        <thead><tr><th>ACOUSTIC at (s)</th><th>Δv ± 95 % (µm/s)</th><th>F measured (nN)</th><th>F predicted (nN)</th></tr></thead>
        <tbody>${windows.map((w) => html`<tr><td>${num(w.on_s, 4)}</td>
          <td>${um(w.delta_v_mm_s)} ± ${um(w.delta_v_ci95_mm_s)}</td>
          <td>${nn(w.force_measured_n)}</td><td>${nn(w.force_predicted_n)}</td></tr>`)}</tbody></table>`
      : html`<p>No ACOUSTIC window in this run.</p>`}`}
  </div>`;
}

export function RunPage({ id }) {
  const [run, setRun] = useState(null);
  const [events, setEvents] = useState([]);
  const [columns, setColumns] = useState(null);
  const files = `${API}/runs/${encodeURIComponent(id)}/files`;
  useEffect(() => {
    call("GET", `/runs/${encodeURIComponent(id)}`).then(setRun, (error) => notify(error.message));
    fetch(`${files}/events.jsonl`).then((r) => (r.ok ? r.text() : ""))
      .then((text) => setEvents(text.split("\n").filter(Boolean).flatMap(eventOf)));
    fetch(`${files}/telemetry.csv`).then((r) => (r.ok ? r.text() : ""))
      .then((text) => text && setColumns(parseCsv(text)));
  }, [id]);
  if (!run) return html`<p>loading run ${id}…</p>`;
  return html`<section class="run" data-testid="run">
    <p><a href="#/runs">← all runs</a></p>
    <h2>Run ${run.id}</h2>
    <dl class="facts">
      <dt>status</dt><dd>${run.status}</dd><dt>reason</dt><dd>${run.reason || "—"}</dd>
      <dt>started</dt><dd>${dateTime(run.started_at)}</dd><dt>ended</dt><dd>${dateTime(run.ended_at)}</dd>
      <dt>duration</dt><dd>${duration(seconds(run))}</dd><dt>frames</dt><dd>${run.frames}</dd>
      <dt>campaign</dt><dd>${run.campaign_id || "—"}</dd>
    </dl>
    <h3>Files</h3>
    <ul class="files" data-testid="run-files">${run.files.map((name) => html`<li>
      <a href=${`${files}/${name}`} download=${name.split("/").pop()}>${name}</a></li>`)}</ul>
    <h3>Report</h3>
    <${RunReport} id=${run.id} running=${run.status === "running"} />
    <h3>Telemetry</h3>
    ${columns ? html`<${TelemetryPlot} columns=${columns} />` : html`<p>loading telemetry…</p>`}
    <h3>Events</h3>
    <${EventTable} events=${events} testid="run-events" />
  </section>`;
}
