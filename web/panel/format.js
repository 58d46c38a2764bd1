// Numbers, times and labels as people read them; units come from the API's field names.

/** A number to `digits` significant digits, without trailing zeros. */
export function num(value, digits = 4) {
  if (value === null || value === undefined || Number.isNaN(value)) return "—";
  const text = Number(value).toPrecision(digits);
  if (text.includes("e")) return text;
  return text.includes(".") ? text.replace(/0+$/, "").replace(/\.$/, "") : text;
}

export function clock(epochS) {
  return new Date(epochS * 1000).toLocaleTimeString([], { hour12: false });
}

export function dateTime(iso) {
  if (!iso) return "—";
  const d = new Date(iso);
  return `${d.toLocaleDateString()} ${d.toLocaleTimeString([], { hour12: false })}`;
}

export function duration(seconds) {
  if (seconds === null || seconds === undefined) return "—";
  const s = Math.max(0, Math.round(seconds));
  const h = Math.floor(s / 3600), m = Math.floor((s % 3600) / 60), r = s % 60;
  return h ? `${h} h ${m} min` : m ? `${m} min ${r} s` : `${r} s`;
}

// Field-name suffix → unit, longest first (the API names every quantity with its unit).
const UNITS = [
  ["_s_per_mm", "s/mm"],
  ["_per_mm_s", "1/(mm·s)"],
  ["_per_mm", "1/mm"],
  ["_mt", "mT"],
  ["_hz", "Hz"],
  ["_mm", "mm"],
  ["_px", "px"],
  ["_deg", "°"],
  ["_vpp", "Vpp"],
  ["_mw", "mW"],
  ["_s", "s"],
];
// Quantities whose names carry no unit suffix.
const UNITLESS = {
  gain: "×",
  cycles: "count",
  canny_low: "grey levels",
  canny_high: "grey levels",
  type: "law",
  direction: "sense",
  profiles: "waveform",
};

/** "f_hover_hz" → ["f hover", "Hz"]. */
export function labelOf(name) {
  for (const [suffix, unit] of UNITS) {
    if (name.endsWith(suffix)) return [name.slice(0, -suffix.length).replaceAll("_", " "), unit];
  }
  return [name.replaceAll("_", " "), UNITLESS[name] || "1"];
}
