// Live plots of the last 60 s (uPlot): x, y, z with the target; the position error; the
// field's rotation rate and B0. ACOUSTIC is shaded, events are marked. Redrawn once per
// animation frame when telemetry came, so memory and work are bounded whatever the rate.
import uPlot from "uplot";
import { useEffect, useRef } from "preact/hooks";

import { html } from "./html.js";
import { stats, telemetryBus } from "./store.js";

export const WINDOW_S = 60;
const X = "#2563eb", Y = "#16a34a", Z = "#9333ea";

/** Columns of numbers (the first is time) holding only the last `windowS` seconds. */
export class Window {
  constructor(columns, windowS = WINDOW_S) {
    this.data = Array.from({ length: columns }, () => []);
    this.windowS = windowS;
  }

  push(row) {
    const t = this.data[0];
    if (t.length && row[0] < t[t.length - 1]) this.clear(); // the server restarted
    row.forEach((v, k) => this.data[k].push(v));
    let old = 0;
    while (old < t.length && t[old] < row[0] - this.windowS) old += 1;
    if (old) for (const column of this.data) column.splice(0, old);
  }

  clear() {
    for (const column of this.data) column.length = 0;
  }
}

/** Shading of ACOUSTIC intervals and a line at each event, drawn under the series. */
function decorations(marks) {
  return (u) => {
    const { ctx, bbox } = u;
    const [t0, t1] = [u.scales.x.min, u.scales.x.max];
    ctx.save();
    ctx.fillStyle = "rgba(245, 158, 11, 0.15)";
    for (const [start, end] of marks.acoustic) {
      const a = Math.max(start, t0), b = Math.min(end === null ? t1 : end, t1);
      if (b <= a) continue;
      const left = u.valToPos(a, "x", true);
      ctx.fillRect(left, bbox.top, u.valToPos(b, "x", true) - left, bbox.height);
    }
    ctx.strokeStyle = "rgba(100, 100, 100, 0.6)";
    ctx.setLineDash([2, 3]);
    for (const event of marks.events) {
      if (event.time_s < t0 || event.time_s > t1) continue;
      const x = Math.round(u.valToPos(event.time_s, "x", true)) + 0.5;
      ctx.beginPath();
      ctx.moveTo(x, bbox.top);
      ctx.lineTo(x, bbox.top + bbox.height);
      ctx.stroke();
    }
    ctx.restore();
  };
}

function chart(element, title, yLabel, series, marks, rightLabel = null) {
  const axes = [{ label: "time (s)" }, { label: yLabel }];
  if (rightLabel) axes.push({ scale: "right", side: 1, label: rightLabel, grid: { show: false } });
  const options = {
    title,
    width: Math.max(300, element.clientWidth),
    height: 170,
    scales: rightLabel ? { x: { time: false }, right: {} } : { x: { time: false } },
    series: [{ label: "time (s)" }, ...series],
    axes,
    hooks: { drawClear: [decorations(marks)] },
    legend: { live: false },
  };
  return new uPlot(options, [[], ...series.map(() => [])], element);
}

// The history is kept from the moment the panel loads, whichever page is on screen.
const history = {
  position: new Window(7),
  error: new Window(4),
  field: new Window(3),
  marks: { acoustic: [], events: [] },
  changed: false,
};
let wasAcoustic = false;

telemetryBus.listen((m) => {
  const { position, error, field, marks } = history;
  if (m.type === "event") {
    marks.events.push(m);
    while (marks.events.length && marks.events[0].time_s < m.time_s - WINDOW_S) marks.events.shift();
    return;
  }
  const t = m.time_s;
  const times = position.data[0];
  if (times.length && t < times[times.length - 1]) {
    marks.acoustic.length = 0; // the server restarted: a new time line
    marks.events.length = 0;
  }
  const e = m.estimate && m.estimate.found ? m.estimate : null;
  position.push([t, e && e.x_mm, e && e.y_mm, e && e.z_mm, ...(m.target_mm || [null, null, null])]);
  error.push([t, ...(m.error_mm || [null, null, null])]);
  field.push([t, m.field.frequency_hz, m.field.field_mt]);
  const acoustic = m.mode === "ACOUSTIC";
  if (acoustic && !wasAcoustic) marks.acoustic.push([t, null]);
  if (!acoustic && wasAcoustic && marks.acoustic.length) marks.acoustic[marks.acoustic.length - 1][1] = t;
  wasAcoustic = acoustic;
  while (marks.acoustic.length && marks.acoustic[0][1] !== null && marks.acoustic[0][1] < t - WINDOW_S) {
    marks.acoustic.shift();
  }
  history.changed = true;
});

export function LivePlots() {
  const box = useRef(null);

  useEffect(() => {
    const { marks } = history;
    const [a, b, c] = box.current.children;
    const charts = [
      [chart(a, "position", "position (mm)", [
        { label: "x (mm)", stroke: X }, { label: "y (mm)", stroke: Y }, { label: "z (mm)", stroke: Z },
        { label: "target x (mm)", stroke: X, dash: [6, 4] }, { label: "target y (mm)", stroke: Y, dash: [6, 4] },
        { label: "target z (mm)", stroke: Z, dash: [6, 4] }], marks), history.position],
      [chart(b, "position error", "error (mm)", [
        { label: "error x (mm)", stroke: X }, { label: "error y (mm)", stroke: Y },
        { label: "error z (mm)", stroke: Z }], marks), history.error],
      [chart(c, "field", "rotation (Hz)", [
        { label: "rotation (Hz)", stroke: "#0891b2" },
        { label: "B0 (mT)", stroke: "#be123c", scale: "right" }], marks, "B0 (mT)"), history.field],
    ];
    history.changed = true;
    let frame = requestAnimationFrame(function redraw() {
      if (history.changed) {
        history.changed = false;
        for (const [plot, window] of charts) plot.setData(window.data);
        stats.plotRedraws += 1;
      }
      frame = requestAnimationFrame(redraw);
    });
    const resize = () => {
      for (const [plot] of charts) plot.setSize({ width: Math.max(300, plot.root.parentElement.clientWidth), height: 170 });
    };
    addEventListener("resize", resize);
    return () => {
      cancelAnimationFrame(frame);
      removeEventListener("resize", resize);
      for (const [plot] of charts) plot.destroy();
    };
  }, []);

  return html`<section class="plots" ref=${box} data-testid="plots"><div></div><div></div><div></div></section>`;
}
