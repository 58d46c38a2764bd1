// The camera's geometry, as GET /state gives it: the two regions (x–y direct, x–z mirrored)
// and the pixel ↔ millimetre map the vision uses, both ways.

/** The pixel (column, row) of a position in one view ("xy" or "xz"). */
export function toPixel(view, name, positionMm) {
  const region = view[name];
  const [x, y, z] = positionMm;
  const lateral = name === "xy" ? y : z;
  const sign = name === "xy" ? view.y_sign : view.z_sign;
  return [
    region.x + (x - view.x_origin_mm) / view.mm_per_px,
    region.y + 0.5 * (region.height - 1) + (sign * lateral) / view.mm_per_px,
  ];
}

/** The view a pixel falls in, and the x and lateral (y or z) millimetres it stands for. */
export function fromPixel(view, column, row) {
  for (const name of ["xy", "xz"]) {
    const r = view[name];
    if (column >= r.x && column < r.x + r.width && row >= r.y && row < r.y + r.height) {
      const sign = name === "xy" ? view.y_sign : view.z_sign;
      return {
        name,
        x_mm: view.x_origin_mm + (column - r.x) * view.mm_per_px,
        lateral_mm: ((row - r.y - 0.5 * (r.height - 1)) * view.mm_per_px) / sign,
      };
    }
  }
  return null;
}

/** The middle of the x–y view, on the channel's axis: a target that is always valid. */
export function centre(view) {
  const x = view.x_origin_mm + 0.5 * view.xy.width * view.mm_per_px;
  return [Math.round(x * 100) / 100, 0, 0];
}
