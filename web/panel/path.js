// FOLLOW: a path of waypoints, built by shift-clicks on either view (x and that view's
// lateral; the other lateral from the waypoint before), edited in a table, sent with
// POST /follow. The path being edited is drawn dashed on both views; the path the rig follows
// (GET /state's `path`) solid, the part behind the reference thicker, with its progress.
import { num } from "./format.js";
import { html } from "./html.js";
import { act } from "./status.js";
import { store, useStore } from "./store.js";
import { toPixel } from "./view.js";

const COLOURS = { editing: "#d946ef", following: "#dc2626" };
const emptyPath = () => ({ waypoints: [], speed_mm_s: "", timeout_s: 600 });

function edited() {
  return store.state.path || emptyPath();
}

function setPath(patch) {
  store.set({ path: { ...edited(), ...patch } });
}

/** A shift-click in view `name` at (x, lateral) mm: one more waypoint at the end. */
export function addWaypoint(name, xMm, lateralMm) {
  const waypoints = edited().waypoints;
  const last = waypoints.length ? waypoints[waypoints.length - 1].position_mm : [xMm, 0, 0];
  const position = [Number(xMm.toFixed(2)), last[1], last[2]];
  position[name === "xy" ? 1 : 2] = Number(lateralMm.toFixed(2));
  setPath({ waypoints: [...waypoints, { position_mm: position, threshold_mm: 0.1, dwell_s: 0 }] });
}

function setWaypoint(index, patch) {
  const waypoints = edited().waypoints.map((w, k) => (k === index ? { ...w, ...patch } : w));
  setPath({ waypoints });
}

function polyline(ctx, view, name, points, colour, width, dashed) {
  if (points.length < 2) return;
  ctx.strokeStyle = colour;
  ctx.lineWidth = width;
  ctx.setLineDash(dashed ? [5, 4] : []);
  ctx.beginPath();
  points.forEach((p, k) => {
    const [c, r] = toPixel(view, name, p);
    if (k) ctx.lineTo(c, r);
    else ctx.moveTo(c, r);
  });
  ctx.stroke();
  ctx.setLineDash([]);
}

function markers(ctx, view, name, points, colour) {
  ctx.fillStyle = colour;
  ctx.font = "11px sans-serif";
  points.forEach((p, k) => {
    const [c, r] = toPixel(view, name, p);
    ctx.beginPath();
    ctx.arc(c, r, 3, 0, 2 * Math.PI);
    ctx.fill();
    ctx.fillText(String(k + 1), c + 4, r - 4);
  });
}

/** The points of `path` up to `alongMm` from its start, where the reference is. */
function done(points, alongMm) {
  const out = [points[0]];
  let left = alongMm;
  for (let k = 1; k < points.length && left > 0; k += 1) {
    const [a, b] = [points[k - 1], points[k]];
    const length = Math.hypot(b[0] - a[0], b[1] - a[1], b[2] - a[2]);
    const f = length > 0 ? Math.min(1, left / length) : 1;
    out.push(a.map((v, i) => v + f * (b[i] - v)));
    left -= length;
  }
  return out;
}

/** Both paths on both views: the one being edited, and the one the rig follows. */
export function drawPaths(ctx, view, snapshot, following) {
  const editing = edited().waypoints.map((w) => w.position_mm.map(Number));
  for (const name of ["xy", "xz"]) {
    polyline(ctx, view, name, editing, COLOURS.editing, 1.5, true);
    markers(ctx, view, name, editing, COLOURS.editing);
    if (!following) continue;
    const points = following.waypoints.map((w) => w.position_mm);
    polyline(ctx, view, name, points, COLOURS.following, 1, false);
    markers(ctx, view, name, points, COLOURS.following);
    const progress = snapshot && snapshot.path_progress;
    if (progress) polyline(ctx, view, name, done(points, progress.along_mm), COLOURS.following, 3, false);
  }
}

function Progress() {
  const progress = useStore((s) => (s.telemetry ? s.telemetry.path_progress : null));
  if (!progress) return null;
  const { waypoint, waypoints, along_mm: along, length_mm: length, dwelling } = progress;
  const where = `waypoint ${waypoint + 1} of ${waypoints}${dwelling ? " (dwelling)" : ""}`;
  return html`<p data-testid="path-progress" role="status">following: ${where}, ${num(along, 3)} of
    ${num(length, 3)} mm <progress max=${length || 1} value=${along}></progress></p>`;
}

export function PathEditor({ can, allowed }) {
  const path = useStore((s) => s.path || emptyPath());
  const input = (value, onInput, name, extra = {}) => html`<input type="number" step="any" name=${name}
    value=${value} onInput=${(e) => onInput(e.target.value)} ...${extra} />`;
  const submit = (event) => {
    event.preventDefault();
    const body = {
      waypoints: path.waypoints.map((w) => ({
        position_mm: w.position_mm.map(Number),
        threshold_mm: Number(w.threshold_mm),
        dwell_s: Number(w.dwell_s),
      })),
      speed_mm_s: path.speed_mm_s === "" ? null : Number(path.speed_mm_s),
      timeout_s: Number(path.timeout_s),
    };
    act("POST", "/follow", body);
  };
  return html`<form class="path" onSubmit=${submit} data-testid="path-form">
    <fieldset disabled=${!can}>
      <legend>FOLLOW: a path (shift-click either view to add a waypoint)</legend>
      ${path.waypoints.length === 0 && html`<p class="muted">no waypoint yet</p>`}
      ${path.waypoints.length > 0 && html`<table data-testid="waypoints">
        <thead><tr><th>#</th><th>x (mm)</th><th>y (mm)</th><th>z (mm)</th><th>threshold (mm)</th><th>dwell (s)</th><th></th></tr></thead>
        <tbody>${path.waypoints.map((w, k) => html`<tr key=${k}>
          <td>${k + 1}</td>
          ${[0, 1, 2].map((axis) => html`<td>${input(w.position_mm[axis], (v) => {
            const position = [...w.position_mm];
            position[axis] = v;
            setWaypoint(k, { position_mm: position });
          }, `waypoint_${k + 1}_${"xyz"[axis]}_mm`)}</td>`)}
          <td>${input(w.threshold_mm, (v) => setWaypoint(k, { threshold_mm: v }), `waypoint_${k + 1}_threshold_mm`, { min: 0 })}</td>
          <td>${input(w.dwell_s, (v) => setWaypoint(k, { dwell_s: v }), `waypoint_${k + 1}_dwell_s`, { min: 0 })}</td>
          <td><button type="button" aria-label=${`remove waypoint ${k + 1}`}
            onClick=${() => setPath({ waypoints: path.waypoints.filter((_, j) => j !== k) })}>✕</button></td>
        </tr>`)}</tbody></table>`}
      <label>speed (mm/s, empty: waypoint to waypoint) ${input(path.speed_mm_s, (v) => setPath({ speed_mm_s: v }), "speed_mm_s", { min: 0 })}</label>
      <label>timeout (s) ${input(path.timeout_s, (v) => setPath({ timeout_s: v }), "path_timeout_s", { min: 0 })}</label>
      <div class="buttons">
        <button type="submit" disabled=${!path.waypoints.length || !allowed.includes("follow")}>FOLLOW</button>
        <button type="button" disabled=${!path.waypoints.length} onClick=${() => store.set({ path: null })}>Clear the path</button>
      </div>
    </fieldset>
    <${Progress} />
  </form>`;
}
