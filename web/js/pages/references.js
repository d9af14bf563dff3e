// References: list, builder (front/rear fits or one fit with a delay from speed and wheelbase,
// scaling options), one reference with x/v/a against the rig's limit lines.
"use strict";

import {api, followJob, jobIdOf, request} from "../api.js";
import {jobProgress} from "./fits.js";
import {busy, el, field, form, input, link, mm, num, numberOrNull, section, select, table, when} from "../ui.js";
import {linePlot} from "../plots.js";

export async function showReferences(view) {
  const list = await api.get("/references?limit=200");
  view.replaceChildren(el("h2", {}, "References"),
    el("p", {}, "A reference is built from a fit (", link("recordings", "pick a recording"), ", fit a window, then “build reference”) or uploaded as a table of x_front, x_rear."),
    section(`Stored references (${list.total})`, table(list.items, [
      ["reference", r => link("reference/" + r.id, `#${r.id} ${r.name}`)], ["from", r => (r.kind === "fits" ? `fit #${r.front_fit_id}${r.rear_fit_id ? ` + #${r.rear_fit_id}` : ""}` : r.source_filename || r.kind)],
      ["duration [s]", r => r.duration_s], ["rear delay [s]", r => r.rear_delay_s],
      ["scale [-]", r => r.usage?.scale], ["limited by", r => r.usage?.scale_limited_by ?? "nothing"],
      ["stroke used [%]", r => r.usage?.excursion_pct], ["velocity used [%]", r => r.usage?.velocity_pct],
      ["", r => link("run-new/" + r.id, "run it →")]], {empty: "no references yet"})));
}

export async function showReferenceBuilder(view, fitId) {
  const [fit, rigs, fits] = await Promise.all([api.get(`/fits/${fitId}`), api.get("/rigs?limit=200"), null]);
  void fits;
  const rec = await api.get(`/recordings/${fit.recording_id}`);
  const others = (await api.get(`/recordings/${fit.recording_id}/fits?limit=200`)).items.filter(f => f.id !== fit.id);
  const rigOptions = [["", "default envelope (the paper's rig)"], ...rigs.items.map(r => [r.id, `${r.name} (stroke ${mm(r.geometry.stroke_m)} mm, wheelbase ${num(r.geometry.wheelbase_m)} m)`, rigs.items.length === 1])];
  const speed = rec.speed_m_s;
  const modeRear = el("div", {class: "rear-mode"});
  const jobBox = el("div", {class: "job"});
  const delayFields = el("div", {class: "delay-fields"},
    field("Speed", input({name: "speed_m_s", type: "number", step: "any", value: speed ?? "", placeholder: "from the recording"}), `m/s; delay = wheelbase / speed${speed ? ` (recording: ${num(speed)} m/s)` : " (the recording has none)"}`),
    field("or a fixed delay", input({name: "delay_s", type: "number", step: "any", min: 0, placeholder: "e.g. 0.1"}), "s (overrides the speed)"));
  const rearFit = field("Rear fit", select({name: "rear_fit_id"}, others.length ? others.map(f => [f.id, `#${f.id} ${f.channel_name} ${num(f.start_s)}–${num(f.end_s)} s`]) : [["", "no other fit of this recording"]]));
  rearFit.hidden = true;
  const mode = select({name: "mode"}, [["delay", "rear = front delayed (one fit)"], ["two", "front and rear from two fits"]]);
  mode.addEventListener("change", () => { delayFields.hidden = mode.value !== "delay"; rearFit.hidden = mode.value !== "two"; });
  modeRear.append(field("Rear actuator", mode), delayFields, rearFit);
  const bodyOf = data => {
    const body = {front_fit_id: fit.id, scale: numberOrNull(data.get("scale")) ?? 1, fade_s: numberOrNull(data.get("fade_s")) ?? 0.5,
      scale_to_fit: !!data.get("scale_to_fit"), scale_to_velocity: !!data.get("scale_to_velocity"), scale_to_acceleration: !!data.get("scale_to_acceleration")};
    if ((data.get("name") || "").trim()) body.name = data.get("name").trim();
    const rig = data.get("rig_id"); if (rig) body.rig_id = +rig;
    const peak = numberOrNull(data.get("target_peak_mm")); if (peak != null) body.target_peak_m = peak / 1e3;
    body.mode = data.get("shaping_mode") || "scale";
    const floor = numberOrNull(data.get("min_damage_kept_pct")); if (floor != null) body.min_damage_kept = floor / 100;
    if (data.get("edit")) {
      body.edit_keep = (numberOrNull(data.get("edit_keep_pct")) ?? 95) / 100;
      const w = numberOrNull(data.get("edit_window_s")); if (w != null) body.edit_window_s = w;
      const fd = numberOrNull(data.get("edit_fade_s")); if (fd != null) body.edit_fade_s = fd;
    }
    if (data.get("mode") === "two") {
      if (!data.get("rear_fit_id")) throw new Error("no rear fit: fit the rear channel first, or use the delay");
      body.rear_fit_id = +data.get("rear_fit_id");
    } else {
      const d = numberOrNull(data.get("delay_s")), s = numberOrNull(data.get("speed_m_s"));
      if (d != null) body.delay_s = d; else if (s != null) body.speed_m_s = s;
    }
    return body;
  };
  const previewBox = el("div", {class: "reference-preview"});
  const f = form("grid reference-form", [
    el("fieldset", {}, el("legend", {}, "Source"),
      el("p", {}, `Front: fit #${fit.id}, ${fit.channel_name}, ${num(fit.start_s)}–${num(fit.end_s)} s, R² ${num(fit.r2)}`),
      field("Name", input({name: "name", placeholder: `${rec.name} #${fit.id}`})), modeRear),
    el("fieldset", {}, el("legend", {}, "Rig and scaling"),
      field("Rig", select({name: "rig_id"}, rigOptions), "its stroke, limits and wheelbase are used"),
      field("Scale", input({name: "scale", type: "number", step: "any", value: 1, min: 0}), "amplitude factor [-]"),
      field("or target peak", input({name: "target_peak_mm", type: "number", step: "any", min: 0}), "mm of the larger actuator excursion"),
      el("label", {class: "check"}, input({type: "checkbox", name: "scale_to_fit", value: 1}), " scale down to fit the stroke"),
      el("label", {class: "check"}, input({type: "checkbox", name: "scale_to_velocity", value: 1}), " scale down to the velocity limit (valve flow)"),
      el("label", {class: "check"}, input({type: "checkbox", name: "scale_to_acceleration", value: 1}), " scale down to the acceleration limit"),
      field("Fade in/out", input({name: "fade_s", type: "number", step: "any", value: 0.5, min: 0}), "s")),
    el("fieldset", {class: "damage-options"}, el("legend", {}, "Durability (damage kept of the road)"),
      field("Fit to the rig by", select({name: "shaping_mode"}, [["scale", "scaling it all (keeps λ^k of the damage)"], ["keep_damage", "keeping damage (attenuate only the excess)"]]),
        "keep damage: the content beyond the velocity/acceleration limits is attenuated, the rest kept at full amplitude"),
      field("Damage floor", input({name: "min_damage_kept_pct", type: "number", step: "any", min: 0, max: 100, placeholder: "e.g. 50"}), "% of the road's pseudo-damage at k = 5; refuse below it"),
      el("label", {class: "check"}, input({type: "checkbox", name: "edit", value: 1}), " fatigue editing: drop low-damage windows to shorten the test"),
      field("keep", input({name: "edit_keep_pct", type: "number", step: "any", min: 50, max: 100, value: 95}), "% of every actuator's damage (k = 3, 5, 8)"),
      field("window", input({name: "edit_window_s", type: "number", step: "any", min: 0, value: 1}), "s"),
      field("splice fade", input({name: "edit_fade_s", type: "number", step: "any", min: 0, value: 0.1}), "s")),
    jobBox,
  ], "Build reference", async data => {
    let ref;
    try {
      ref = await request("/references?async=true", {method: "POST", json: bodyOf(data)});
      const job = jobIdOf(ref);
      if (job != null) ref = await followJob(job, jobProgress(jobBox, job));
    } catch (e) { throw friendly(e); }
    location.hash = "reference/" + ref.id;
  });
  f.id = "reference-form";
  // Preview: the same build without storing it (POST /references/preview); plots x/v/a against the limits
  const previewButton = el("button", {type: "button", class: "secondary preview-button"}, "Preview against the limits");
  previewButton.addEventListener("click", () => busy(previewButton, f.errorBox, async () => {
    previewBox.replaceChildren();
    let p;
    try {
      p = await request("/references/preview?async=true", {method: "POST", json: bodyOf(new FormData(f))});
      const job = jobIdOf(p);
      if (job != null) p = (await followJob(job, jobProgress(jobBox, job))).preview;
    } catch (e) {
      previewBox.replaceChildren(el("p", {class: "muted"}, "no preview: the reference would be refused (reason under the form)"));
      throw friendly(e);
    }
    const u = p.usage || {};
    previewBox.replaceChildren(section(`Preview (not stored): ${num(p.duration_s, 4)} s, scale ${num(u.scale)}${u.scale_limited_by ? ` (limited by ${u.scale_limited_by.replace("_", " ")})` : ""}, rear delay ${num(p.rear_delay_s)} s`,
      ...(u.warnings || []).map(w => el("p", {class: "warning"}, w)),
      usageTable(u), damageShaping(p.options?.damage_shaping), ...xvaPlots(p, u)));
  }, "building preview…"));
  f.querySelector(".form-actions").append(previewButton);
  view.replaceChildren(el("h2", {}, "Build a reference"), el("p", {}, link("fit/" + fit.id, "← fit #" + fit.id)),
    el("p", {class: "hint"}, "The reference is checked against the rig's stroke (with margin), valve-flow velocity and acceleration limits before it is stored; a refusal says which limit and by how much."),
    section("Reference", f), previewBox);
}

// The API names its options; say which box to tick.
function friendly(e) {
  e.message = e.message.replace("(scale_to_velocity)", "(tick “scale down to the velocity limit”)")
    .replace("(scale_to_acceleration)", "(tick “scale down to the acceleration limit”)")
    .replace("(scale_to_fit)", "(tick “scale down to fit the stroke”)")
    .replace("(min_damage_kept)", "(the damage floor)").replace("(edit_keep)", "(the editing's “keep”)");
  return e;
}

// What the damage options did (options.damage_shaping): damage kept of the road per actuator and k,
// against global scaling; the largest deviation (keep damage); the time saved (editing).
function damageShaping(rep) {
  if (!rep) return null;
  const ks = Object.keys(rep.worst_damage_kept || {}).sort((a, b) => +a - +b);
  const pc = v => (typeof v === "number" ? `${num(100 * v, 3)} %` : "–");
  const rows = Object.entries(rep.damage_kept || {}).map(([act, d]) => ({act, d}));
  if (rep.global_scaling) rows.push({act: `scaling it all (×${num(rep.global_scaling.scale, 3)})`, d: rep.global_scaling.damage_kept});
  const ed = rep.editing;
  return el("div", {class: "damage-shaping"},
    el("h4", {}, `Damage kept of the road (${rep.mode === "keep_damage" ? "keep damage" : "scaled"}${ed ? ", edited" : ""})`),
    table(rows, [["", r => r.act], ...ks.map(k => [`k = ${k}`, r => pc(r.d[k])]),
      ["largest deviation", r => (rep.max_deviation_m?.[r.act] != null ? `${num(1e3 * rep.max_deviation_m[r.act], 3)} mm` : "")]]),
    ed ? el("p", {}, `Fatigue editing: ${num(ed.source_duration_s, 4)} s → ${num(ed.edited_duration_s, 4)} s, ` +
      `${num(ed.time_saved_s, 4)} s saved (${num(ed.time_saved_pct, 3)} %), ${ed.splices_s.length} splices; ` +
      `re-shaped at scale ${num(ed.reshape_scale, 4)}`) : null,
    el("p", {class: "muted"}, "pseudo-damage Σ n S^k of the actuator displacement, this reference over the road at the requested scale" +
      (rep.counted ? " (counted)" : " (exact: (scale / requested)^k)")));
}

// x [mm], v, a of both actuators against the rig's limit lines (s: {t_s, x_m, v_m_s, a_m_s2}).
function xvaPlots(s, u) {
  const col = (a, i, k = 1) => a.map(r => r[i] * k);
  const lo = (u.mid_stroke_m - u.excursion_available_m) * 1e3, hi = (u.mid_stroke_m + u.excursion_available_m) * 1e3;
  const vmax = u.max_velocity_m_s, amax = u.max_acceleration_m_s2;
  return [
    linePlot({title: "Displacement (actuator position)", x: s.t_s, series: [{label: "front", y: col(s.x_m, 0, 1e3)}, {label: "rear", y: col(s.x_m, 1, 1e3), color: "#d2691e"}],
      limits: [{value: hi, label: `upper limit ${num(hi)} mm`}, {value: lo, label: `lower limit ${num(lo)} mm`}], xLabel: "t [s]", yLabel: "x [mm]", height: 220}),
    linePlot({title: "Velocity", x: s.t_s, series: [{label: "front", y: col(s.v_m_s, 0)}, {label: "rear", y: col(s.v_m_s, 1), color: "#d2691e"}],
      limits: [{value: vmax, label: `+${num(vmax)} m/s`}, {value: -vmax, label: `−${num(vmax)} m/s`}], xLabel: "t [s]", yLabel: "v [m/s]", height: 200}),
    linePlot({title: "Acceleration", x: s.t_s, series: [{label: "front", y: col(s.a_m_s2, 0)}, {label: "rear", y: col(s.a_m_s2, 1), color: "#d2691e"}],
      limits: [{value: amax, label: `+${num(amax)} m/s²`}, {value: -amax, label: `−${num(amax)} m/s²`}], xLabel: "t [s]", yLabel: "a [m/s²]", height: 200})];
}

function usageTable(u) {
  const pair = (a, conv = v => v) => (Array.isArray(a) ? `${num(conv(a[0]))} / ${num(conv(a[1]))}` : "–");
  return table([
    ["stroke", `${pair(u.x_min_m, v => v * 1e3)} … ${pair(u.x_max_m, v => v * 1e3)} mm (min … max, front / rear)`, `${mm(u.mid_stroke_m - u.excursion_available_m)} … ${mm(u.mid_stroke_m + u.excursion_available_m)} mm`, u.excursion_pct],
    ["velocity", `${pair(u.peak_velocity_m_s)} m/s`, `${num(u.max_velocity_m_s)} m/s`, u.velocity_pct],
    ["acceleration", `${pair(u.peak_acceleration_m_s2)} m/s²`, `${num(u.max_acceleration_m_s2)} m/s²`, u.acceleration_pct]],
  [["quantity", r => r[0]], ["peak (front / rear)", r => r[1]], ["limit", r => r[2]], ["used [%]", r => r[3]]]);
}

export async function showReference(view, id) {
  const ref = await api.get(`/references/${id}`);
  const u = ref.usage || {};
  const rate = Math.max(50, Math.min(1000, 6000 / Math.max(ref.duration_s, 0.1)));
  const s = await api.get(`/references/${id}/samples?rate=${rate.toFixed(3)}`);
  const plotsXVA = xvaPlots(s, u);
  view.replaceChildren(el("h2", {}, `Reference #${ref.id}: ${ref.name}`),
    el("p", {class: "muted"}, ref.kind === "fits" ? ["from ", link("fit/" + ref.front_fit_id, "fit #" + ref.front_fit_id), ref.rear_fit_id ? [" and ", link("fit/" + ref.rear_fit_id, "fit #" + ref.rear_fit_id)] : ` with the rear delayed by ${num(ref.rear_delay_s)} s`] : `uploaded from ${ref.source_filename}`,
      ` · ${num(ref.duration_s, 5)} s · fades ${num(u.fade_s)} s · scale ${num(u.scale)}${u.scale_limited_by ? ` (limited by ${u.scale_limited_by.replace("_", " ")})` : ""}`),
    ...(u.warnings || []).map(w => el("p", {class: "warning"}, w)),
    el("p", {}, link("run-new/" + ref.id, "Run this reference on a rig →")),
    section("Against the rig's limits", usageTable(u)),
    ref.options?.damage_shaping ? section("Durability", damageShaping(ref.options.damage_shaping)) : null,
    section("x, v, a against the limits (sampled at " + num(rate, 3) + " Hz)", ...plotsXVA));
  void when;
}
