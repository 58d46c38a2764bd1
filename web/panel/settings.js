// Settings of the coils, control, vision and acoustics: forms built from the API's own schema
// (so the panel copies no list of fields), current values, unsaved-change marks, apply. A
// refusal shows beside its field: the limit's name, value and maximum, or the field's error.
// The acoustic form previews what it would do to the transducer before anything is sent.
import { useEffect, useRef, useState } from "preact/hooks";

import { ApiError, call } from "./api.js";
import { AcousticScan, HoverCalibration } from "./calibrate.js";
import { labelOf, num } from "./format.js";
import { html } from "./html.js";
import { useControl } from "./live.js";
import { notify, useStore } from "./store.js";

const SECTIONS = [
  ["coils", "Coils (drive field)", "DriveConfig"],
  ["control", "Control law", "ControlConfig"],
  ["vision", "Vision", "VisionConfig"],
  ["acoustic", "Acoustic waveform (at the generator)", "AcousticConfig"],
];

let openapi = null;
async function schemas() {
  if (!openapi) openapi = await call("GET", "/openapi.json", undefined, "");
  return openapi.components.schemas;
}

function resolve(all, schema) {
  if (schema.$ref) return resolve(all, all[schema.$ref.split("/").pop()]);
  if (schema.anyOf) {
    const inner = schema.anyOf.find((s) => s.type !== "null");
    return { ...resolve(all, inner), nullable: true, default: schema.default };
  }
  return schema;
}

const key = (path) => path.join(".");
const get = (value, path) => path.reduce((v, k) => (v === null || v === undefined ? v : v[k]), value);
function set(value, path, leaf) {
  if (!path.length) return leaf;
  const copy = Array.isArray(value) ? [...value] : { ...value };
  copy[path[0]] = set(value[path[0]], path.slice(1), leaf);
  return copy;
}

/** The form's draft as the API wants it: numbers as numbers. */
function typed(all, schema, value) {
  const s = resolve(all, schema);
  if (value === null || value === undefined) return value;
  if (s.type === "number" || s.type === "integer") return value === "" ? NaN : Number(value);
  if (s.type === "array" && s.prefixItems) return value.map((v, k) => typed(all, s.prefixItems[k], v));
  if (s.type === "object" && s.properties) {
    return Object.fromEntries(Object.entries(s.properties).map(([k, p]) => [k, typed(all, p, value[k])]));
  }
  return value;
}

/** The field a limit refusal stems from, to show it beside. */
function fieldOfLimit(section, limit) {
  if (section === "acoustic") {
    if (/band|frequency/i.test(limit)) return "frequency_hz";
    if (/duty/i.test(limit)) return "burst.cycles";
    return "amplitude_vpp";
  }
  return "field_mt";
}

function Field({ all, schema, path, name, draft, current, errors, onChange, axisNames }) {
  const s = resolve(all, schema);
  const value = get(draft, path);
  if (s.type === "object" && s.properties) {
    const on = value !== null && value !== undefined;
    return html`<fieldset class="group"><legend>${labelOf(name)[0]}</legend>
      ${s.nullable && html`<label class="toggle"><input type="checkbox" name=${`${key(path)}.on`} checked=${on}
        onChange=${(e) => onChange(path, e.target.checked ? get(current, path) || s.default || {} : null)} /> on</label>`}
      ${on && Object.entries(s.properties).map(([k, p]) => html`<${Field} all=${all} schema=${p} path=${[...path, k]}
        name=${k} draft=${draft} current=${current} errors=${errors} onChange=${onChange} />`)}
    </fieldset>`;
  }
  if (s.type === "array" && s.prefixItems) {
    const names = s.prefixItems.length === 3 ? ["x", "y", "z"] : s.prefixItems.length === 2 && /axis|range/.test(name) ? ["low", "high"] : ["y", "z"];
    const [text, unit] = labelOf(name);
    return html`<fieldset class="group"><legend>${text} (${unit})</legend>
      ${s.prefixItems.map((p, k) => html`<${Field} all=${all} schema=${p} path=${[...path, k]} name=${name}
        axisNames=${names[k]} draft=${draft} current=${current} errors=${errors} onChange=${onChange} />`)}
    </fieldset>`;
  }
  const [text, unit] = labelOf(name);
  const label = axisNames ? `${axisNames}` : `${text} (${unit})`;
  const dirty = String(value) !== String(get(current, path));
  const error = errors[key(path)];
  const id = `setting-${key(path)}`;
  const input = s.enum
    ? html`<select id=${id} name=${key(path)} value=${value} onChange=${(e) => onChange(path, e.target.value)}>
        ${s.enum.map((option) => html`<option value=${option}>${option}</option>`)}</select>`
    : html`<input id=${id} name=${key(path)} type="number" step="any" value=${value}
        min=${s.minimum ?? s.exclusiveMinimum} max=${s.maximum ?? s.exclusiveMaximum}
        onInput=${(e) => onChange(path, e.target.value)} />`;
  return html`<div class=${`field ${dirty ? "dirty" : ""} ${error ? "refused" : ""}`}>
    <label for=${id}>${label}${dirty && html`<span class="unsaved" title="not applied yet"> •</span>`}</label>
    ${input}
    ${error && html`<span class="error" data-testid="field-error">${error}</span>`}
  </div>`;
}

function Preview({ draft, all, schema }) {
  const [preview, setPreview] = useState(null);
  const band = useStore((s) => s.server && s.server.limits.transducer_band_hz);
  useEffect(() => {
    const timer = setTimeout(async () => {
      try {
        setPreview(await call("POST", "/settings/acoustic/preview", typed(all, schema, draft)));
      } catch (error) {
        setPreview({ invalid: error.message });
      }
    }, 120);
    return () => clearTimeout(timer);
  }, [JSON.stringify(draft)]);
  if (!preview) return null;
  if (preview.invalid) return html`<div class="preview refused" data-testid="preview">${preview.invalid}</div>`;
  const frequency = Number(draft.frequency_hz);
  const inBand = band && frequency >= band[0] && frequency <= band[1];
  return html`<div class=${`preview ${preview.allowed ? "allowed" : "refused"}`} data-testid="preview">
    <h3>Preview (nothing sent)</h3>
    <dl>
      <dt>transducer</dt><dd>${num(preview.transducer_vpp)} Vpp of ${num(preview.transducer_max_vpp)} Vpp max</dd>
      <dt>generator</dt><dd>${num(preview.generator_vpp)} Vpp (RF input max ${num(preview.rf_max_input_vpp)} Vpp)</dd>
      <dt>duty</dt><dd>${num(preview.duty * 100, 3)} %</dd>
      <dt>mean power</dt><dd>${num(preview.mean_power_mw)} mW of ${num(preview.mean_power_max_mw)} mW max</dd>
      ${band && html`<dt>band</dt><dd>${num(band[0] / 1e6)}–${num(band[1] / 1e6)} MHz: ${inBand ? "inside" : "outside"}</dd>`}
    </dl>
    <p data-testid="preview-verdict">${preview.allowed ? "within every limit" : `refused: ${preview.refusal}`}</p>
  </div>`;
}

function SettingsForm({ name, title, schemaName, all, can }) {
  const [current, setCurrent] = useState(null);
  const [draft, setDraft] = useState(null);
  const [errors, setErrors] = useState({});
  const [message, setMessage] = useState(null);
  const loaded = useRef(false);
  // A setting applied from elsewhere (another operator, a campaign) reloads an unedited form.
  const applied = useStore((s) => s.events.filter((e) => e.kind === "setting").length);
  const load = async () => {
    const value = await call("GET", `/settings/${name}`);
    setCurrent(value);
    setDraft(value);
    setErrors({});
  };
  useEffect(() => {
    const untouched = draft === current;
    if (!loaded.current || untouched) {
      loaded.current = true;
      load().catch((error) => notify(error.message));
    }
  }, [applied]);
  if (!draft) return html`<section class="settings"><h2>${title}</h2><p>loading…</p></section>`;
  const schema = all[`${schemaName}-Input`] || all[schemaName];
  const change = (path, value) => {
    setDraft(set(draft, path, value));
    setErrors({ ...errors, [key(path)]: undefined });
    setMessage(null);
  };
  const apply = async (event) => {
    event.preventDefault();
    try {
      const value = await call("PUT", `/settings/${name}`, typed(all, schema, draft));
      setCurrent(value);
      setDraft(value);
      setErrors({});
      setMessage({ ok: true, text: "applied" });
    } catch (error) {
      const detail = error instanceof ApiError ? error.detail : null;
      const found = {};
      if (detail && detail.limit !== undefined) {
        found[fieldOfLimit(name, detail.limit)] = `limit "${detail.limit}": ${num(detail.value)} ${detail.unit} > maximum ${num(detail.maximum)} ${detail.unit}`;
      } else if (Array.isArray(detail)) {
        for (const d of detail) found[d.loc.filter((p) => p !== "body").join(".")] = d.msg;
      }
      setErrors(found);
      setMessage({ ok: false, text: error.message });
    }
  };
  const dirty = JSON.stringify(typed(all, schema, draft)) !== JSON.stringify(current);
  return html`<form class="settings" data-testid=${`settings-${name}`} onSubmit=${apply}>
    <h2>${title}${dirty && html`<span class="unsaved"> • unsaved changes</span>`}</h2>
    <fieldset disabled=${!can}>
      ${Object.entries(schema.properties).map(([k, p]) => html`<${Field} all=${all} schema=${p} path=${[k]}
        name=${k} draft=${draft} current=${current} errors=${errors} onChange=${change} />`)}
    </fieldset>
    ${name === "acoustic" && html`<${Preview} draft=${draft} all=${all} schema=${schema} />`}
    <div class="buttons">
      <button type="submit" disabled=${!can || !dirty}>Apply</button>
      <button type="button" disabled=${!dirty} onClick=${() => { setDraft(current); setErrors({}); }}>Revert</button>
      <button type="button" onClick=${() => load().catch((e) => notify(e.message))}>Reload</button>
    </div>
    ${message && html`<p class=${message.ok ? "ok" : "error"} data-testid="settings-message" role="status">${message.text}</p>`}
  </form>`;
}

export function SettingsPage() {
  const control = useControl();
  const [all, setAll] = useState(null);
  useEffect(() => {
    schemas().then(setAll, (error) => notify(error.message));
  }, []);
  if (!all) return html`<p>loading the settings' schema…</p>`;
  const can = control.can && !control.campaign;
  return html`<div class="settings-page">
    ${!can && html`<p class="readonly">${control.campaign ? "a campaign is running" : control.why}</p>`}
    ${SECTIONS.map(([name, title, schemaName]) => html`<${SettingsForm} key=${name} name=${name} title=${title}
      schemaName=${schemaName} all=${all} can=${can} />`)}
    <${HoverCalibration} can=${can} />
    <${AcousticScan} can=${can} />
  </div>`;
}
