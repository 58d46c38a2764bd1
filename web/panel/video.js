// Live two-view video on a canvas, with the overlay drawn here from the telemetry of the same
// frame, or the latest before it (each video message starts with its frame number; both come
// at the display's rate, not always of the same frames): regions, estimate, target, its
// threshold box, the last seconds' trail, a learned outline while it is proposed, FOLLOW's
// paths. A click sets the target: x–y view → x, y; x–z → x, z (or, after "Learn this swimmer",
// picks the swimmer); a shift-click adds a waypoint to the path being edited.
// The video socket closes while the tab is hidden.
import { useEffect, useRef } from "preact/hooks";

import { Channel } from "./connection.js";
import { html } from "./html.js";
import { drawLearned, learnAt } from "./learn.js";
import { addWaypoint, drawPaths } from "./path.js";
import { stats, store, telemetryBus } from "./store.js";
import { centre, fromPixel, toPixel } from "./view.js";

const FRAMES_KEPT = 300; // telemetry kept to pair with late video frames

/** The telemetry of `frame`, or of the latest frame before it that has some. */
function telemetryOf(frames, frame) {
  const exact = frames.get(frame);
  if (exact) return exact;
  let best;
  for (const [number, message] of frames) {
    if (number <= frame && (!best || number > best.frame)) best = message;
  }
  return best;
}
const TRAIL_S = 5;
const COLOURS = { region: "#3b82f6", estimate: "#16a34a", target: "#dc2626", trail: "#f59e0b", pending: "#d946ef" };

function cross(ctx, [column, row], colour, size = 8, dashed = false) {
  ctx.strokeStyle = colour;
  ctx.lineWidth = 2;
  ctx.setLineDash(dashed ? [3, 3] : []);
  ctx.beginPath();
  ctx.moveTo(column - size, row);
  ctx.lineTo(column + size, row);
  ctx.moveTo(column, row - size);
  ctx.lineTo(column, row + size);
  ctx.stroke();
  ctx.setLineDash([]);
}

function drawOverlay(ctx, view, snapshot, trail, pending) {
  ctx.lineWidth = 1;
  ctx.strokeStyle = COLOURS.region;
  for (const name of ["xy", "xz"]) {
    const r = view[name];
    ctx.strokeRect(r.x + 0.5, r.y + 0.5, r.width - 1, r.height - 1);
    ctx.fillStyle = COLOURS.region;
    ctx.font = "12px sans-serif";
    ctx.fillText(name === "xy" ? "x–y (direct)" : "x–z (mirror)", r.x + 4, r.y + 14);
  }
  for (const name of ["xy", "xz"]) {
    if (trail.length > 1) {
      ctx.strokeStyle = COLOURS.trail;
      ctx.lineWidth = 1.5;
      ctx.beginPath();
      trail.forEach(([, p], k) => {
        const [c, r] = toPixel(view, name, p);
        if (k) ctx.lineTo(c, r);
        else ctx.moveTo(c, r);
      });
      ctx.stroke();
    }
    if (snapshot && snapshot.target_mm) {
      const [c, r] = toPixel(view, name, snapshot.target_mm);
      cross(ctx, [c, r], COLOURS.target);
      if (snapshot.threshold_mm) {
        const half = snapshot.threshold_mm / view.mm_per_px;
        ctx.strokeStyle = COLOURS.target;
        ctx.lineWidth = 1;
        ctx.strokeRect(c - half, r - half, 2 * half, 2 * half);
      }
    }
    const e = snapshot && snapshot.estimate;
    if (e && e.found) cross(ctx, toPixel(view, name, [e.x_mm, e.y_mm, e.z_mm]), COLOURS.estimate, 10);
    const shown = snapshot && snapshot.target_mm;
    if (pending && !(shown && pending.every((v, k) => Math.abs(v - shown[k]) < 1e-6))) {
      cross(ctx, toPixel(view, name, pending), COLOURS.pending, 12, true);
    }
  }
}

export function Video() {
  const canvas = useRef(null);
  const label = useRef(null);

  useEffect(() => {
    const frames = new Map();
    const trail = [];
    const offTelemetry = telemetryBus.listen((m) => {
      if (m.type !== "telemetry") return;
      frames.set(m.frame, m);
      if (frames.size > FRAMES_KEPT) frames.delete(frames.keys().next().value);
      const e = m.estimate;
      if (e && e.found) trail.push([m.time_s, [e.x_mm, e.y_mm, e.z_mm]]);
      while (trail.length && trail[0][0] < m.time_s - TRAIL_S) trail.shift();
      if (trail.length && trail[trail.length - 1][0] > m.time_s) trail.length = 0; // a restart
    });

    let pending = null;
    let busy = false;
    async function drawLatest() {
      busy = true;
      while (pending) {
        const data = pending;
        pending = null;
        const frame = Number(new DataView(data).getBigUint64(0));
        const bitmap = await createImageBitmap(new Blob([new Uint8Array(data, 8)], { type: "image/jpeg" }));
        const c = canvas.current;
        if (c && !document.hidden) { // a frame decoded after the tab was hidden is not drawn
          if (c.width !== bitmap.width || c.height !== bitmap.height) {
            c.width = bitmap.width;
            c.height = bitmap.height;
          }
          const ctx = c.getContext("2d");
          ctx.drawImage(bitmap, 0, 0);
          const view = store.state.server && store.state.server.view;
          const snapshot = telemetryOf(frames, frame);
          if (view) drawOverlay(ctx, view, snapshot, trail, store.state.target);
          if (view) drawPaths(ctx, view, snapshot, store.state.server.path);
          drawLearned(ctx);
          label.current.textContent = `frame ${frame}`;
          stats.videoFrames += 1;
        }
        bitmap.close();
      }
      busy = false;
    }
    const channel = new Channel("video", {
      binary: true,
      onMessage: (data) => {
        pending = data; // only the newest waits: a slow page skips frames
        if (!busy) drawLatest();
      },
      onState: (state) => {
        if (!label.current || state === "connected") return;
        label.current.textContent = document.hidden ? "video paused (tab hidden)" : `video ${state}`;
      },
    });
    const visibility = () => {
      if (document.hidden) channel.close();
      else channel.open();
    };
    document.addEventListener("visibilitychange", visibility);
    visibility();
    return () => {
      document.removeEventListener("visibilitychange", visibility);
      channel.close();
      offTelemetry();
    };
  }, []);

  const click = (event) => {
    const view = store.state.server && store.state.server.view;
    const c = canvas.current;
    if (!view || !c.width) return;
    const box = c.getBoundingClientRect();
    const column = ((event.clientX - box.left) / box.width) * c.width;
    const row = ((event.clientY - box.top) / box.height) * c.height;
    if (store.state.learn && store.state.learn.picking) {
      learnAt([column, row]); // "Learn this swimmer": this click picks it
      return;
    }
    const hit = fromPixel(view, column, row);
    if (!hit) return;
    if (event.shiftKey) {
      addWaypoint(hit.name, hit.x_mm, hit.lateral_mm);
      return;
    }
    const target = [...(store.state.target || centre(view))];
    target[0] = Number(hit.x_mm.toFixed(2));
    target[hit.name === "xy" ? 1 : 2] = Number(hit.lateral_mm.toFixed(2));
    store.set({ target });
  };

  return html`<section class="video">
    <canvas ref=${canvas} data-testid="video" onClick=${click}
      title="Click in either view to set the INITIALIZE target; shift-click to add a FOLLOW waypoint"></canvas>
    <div class="caption"><span ref=${label}>video connecting</span>
      <span class="legend"><i style="color:${COLOURS.estimate}">+ estimate</i>
      <i style="color:${COLOURS.target}">+ target, threshold</i>
      <i style="color:${COLOURS.trail}">— trail ${TRAIL_S} s</i>
      <i style="color:${COLOURS.pending}">+ new target, ┄ path being edited</i>
      <i style="color:#0891b2">○ learned outline</i></span></div>
  </section>`;
}
