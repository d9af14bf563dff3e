// DOM helpers shared by the pages: elements, tables, numbers with units, forms that show their
// errors next to themselves, busy buttons, progress bars, flags and events in words.
"use strict";

export function el(tag, attrs, ...children) {
  const e = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs || {})) {
    if (v == null || v === false) continue;
    if (k.startsWith("on")) e.addEventListener(k.slice(2), v);
    else if (k === "class") e.className = v;
    else e.setAttribute(k, v === true ? "" : v);
  }
  for (const c of children.flat(Infinity)) {
    if (c == null || c === false) continue;
    e.append(c instanceof Node ? c : document.createTextNode(String(c)));
  }
  return e;
}

export const link = (hash, text) => el("a", {href: "#" + hash}, text);

// A number with sensible digits; integers stay integers.
export function num(v, digits = 4) {
  if (typeof v !== "number" || !Number.isFinite(v)) return v == null ? "–" : String(v);
  if (Number.isInteger(v)) return String(v);
  const a = Math.abs(v);
  if (a !== 0 && (a < 1e-3 || a >= 1e6)) return v.toExponential(digits - 1);
  return String(+v.toPrecision(digits));
}

// A value with its unit: "12.5 mm", "0.199 m/s".
export const withUnit = (v, unit, digits) => (v == null ? "–" : `${num(v, digits)} ${unit}`.trim());
export const mm = v => (typeof v === "number" && Number.isFinite(v) ? Number(num(v * 1e3, 4)) : "–");
export const pct = v => (typeof v === "number" ? `${Math.round(100 * v)} %` : "–");

export function fileSize(bytes) {
  if (typeof bytes !== "number") return "–";
  if (bytes < 1000) return `${bytes} bytes`;
  if (bytes < 1e6) return `${num(bytes / 1e3, 3)} kB`;
  return `${num(bytes / 1e6, 3)} MB`;
}

export function duration(s) {
  if (typeof s !== "number" || !Number.isFinite(s)) return "–";
  if (s < 120) return `${num(s, 3)} s`;
  if (s < 7200) return `${Math.floor(s / 60)} min ${Math.round(s % 60)} s`;
  return `${Math.floor(s / 3600)} h ${Math.round((s % 3600) / 60)} min`;
}

export function when(iso) {
  if (!iso) return "–";
  const d = new Date(iso);
  return Number.isNaN(+d) ? iso : d.toISOString().replace("T", " ").slice(0, 19) + " UTC";
}

// table(rows, [[header, row => value, {unit}], ...]); numbers right-aligned.
export function table(rows, columns, {empty = "nothing yet", cls} = {}) {
  if (!rows.length) return el("p", {class: "muted empty"}, empty);
  return el("table", {class: cls},
    el("thead", {}, el("tr", {}, columns.map(c => el("th", {}, c[0])))),
    el("tbody", {}, rows.map(r => el("tr", {}, columns.map(c => {
      const v = c[1](r);
      return el("td", {class: typeof v === "number" ? "num" : ""}, v instanceof Node ? v : typeof v === "number" ? num(v) : v ?? "");
    })))));
}

export const section = (title, ...body) => el("section", {class: "card"}, el("h3", {}, title), ...body);

// Quality flags in words (the API's names stay in a tooltip).
const FLAG_WORDS = {
  irregular_time: "irregular time base",
  gaps: "gaps in the time base",
  duplicate_timestamps: "repeated timestamps",
  duplicate_rows: "repeated rows",
  clipping: "clipped (sensor at its rail)",
  flat_segments: "flat segments (stuck or held)",
  dc_offset: "DC offset (e.g. gravity not removed)",
  unknown_unit: "unit missing or unknown",
  resampled: "resampled to a uniform rate",
  padding_stripped: "end padding removed",
  interpolated_to_uniform: "interpolated to a uniform time base",
};
export const flagWords = f => FLAG_WORDS[f] || f.replaceAll("_", " ");
export const flagBadge = (f, kind = "warn") => el("span", {class: `badge ${kind}`, title: f}, flagWords(f));

const STATE_WORDS = {queued: "queued", claimed: "claimed by a worker", running: "running", completed: "completed",
  failed: "failed", aborted: "aborted", interrupted: "interrupted (worker lost)", active: "active", paused: "paused",
  cancelled: "cancelled"};
export const stateBadge = s => el("span", {class: `state state-${s}`}, STATE_WORDS[s] || s);

const ACTUATOR = {0: "front", 1: "rear"};
// A supervisor event as a sentence: "12.345 s, front: following error 6.1 mm > 5 mm (following_error)".
export function eventText(e) {
  if (typeof e !== "object" || e == null) return String(e);
  const parts = [];
  if (typeof e.t_s === "number") parts.push(`at ${num(e.t_s, 5)} s`);
  if (e.actuator in ACTUATOR) parts.push(`${ACTUATOR[e.actuator]} actuator`);
  const name = (e.name || "event").replaceAll("_", " ");
  let text = e.message || name;
  if (e.message && !e.message.includes(name)) text = `${name}: ${e.message}`;
  if (typeof e.value === "number" && !e.message) text += ` (value ${num(e.value)})`;
  return (parts.length ? parts.join(", ") + ": " : "") + text;
}

export function progressBar(fraction, label) {
  const f = Math.max(0, Math.min(1, fraction || 0));
  return el("div", {class: "progress", role: "progressbar", "aria-valuenow": Math.round(100 * f), "aria-valuemin": 0, "aria-valuemax": 100},
    el("div", {class: "bar", style: `width:${(100 * f).toFixed(1)}%`}),
    el("span", {class: "label"}, label ?? `${Math.round(100 * f)} %`));
}

// The error box of a form or button: shown next to what caused it, in words.
export function errorBox() {
  const box = el("p", {class: "form-error", role: "alert", hidden: true});
  box.show = err => { box.textContent = err?.message || String(err); box.hidden = false; };
  box.clear = () => { box.textContent = ""; box.hidden = true; };
  return box;
}

// Run an action with its button disabled and a busy label; errors go to `box`.
export async function busy(button, box, action, busyLabel = "working…") {
  const label = button.textContent;
  button.disabled = true;
  button.classList.add("busy");
  button.textContent = busyLabel;
  box?.clear();
  try {
    return await action();
  } catch (e) {
    if (box) box.show(e); else throw e;
    return undefined;
  } finally {
    button.disabled = false;
    button.classList.remove("busy");
    button.textContent = label;
  }
}

// A button whose action's error is shown right beside it.
export function actionButton(text, action, {cls, busyLabel, title} = {}) {
  const box = errorBox();
  const b = el("button", {type: "button", class: cls, title});
  b.textContent = text;
  b.addEventListener("click", () => busy(b, box, action, busyLabel));
  return el("span", {class: "action"}, b, box);
}

// A labelled form field; `hint` says what is expected, with its unit.
export function field(label, input, hint) {
  return el("label", {class: "field"}, el("span", {class: "field-label"}, label), input,
    hint ? el("small", {class: "hint"}, hint) : null);
}

export const input = attrs => el("input", attrs);
export const select = (attrs, options) => el("select", attrs, options.map(o =>
  Array.isArray(o) ? el("option", {value: o[0], selected: o[2] || null}, o[1]) : el("option", {value: o}, o)));

// form(children, onSubmit(data, form)): submit button busy while it runs, error under the form.
export function form(cls, children, submitText, onSubmit) {
  const box = errorBox();
  const submit = el("button", {type: "submit", class: "primary"}, submitText);
  const f = el("form", {class: cls, novalidate: true}, children, el("div", {class: "form-actions"}, submit), box);
  f.addEventListener("submit", ev => {
    ev.preventDefault();
    busy(submit, box, () => onSubmit(new FormData(f), f));
  });
  f.errorBox = box;
  return f;
}

export const numberOrNull = v => (v === null || v === undefined || String(v).trim() === "" ? null : Number(v));
