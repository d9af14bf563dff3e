// Drive iteration: replicate a recorded response (axle accelerations) on a rig. A create form
// (recording, channel mapping, rig, controller, settings with units), the list, and one iteration
// (progress, convergence plot, scores per iteration, FRF magnitude / phase / coherence, runs, final reference).
"use strict";

import {api} from "../api.js";
import {actionButton, el, field, form, input, link, num, numberOrNull, progressBar, section, select, stateBadge, table, when} from "../ui.js";
import {linePlot} from "../plots.js";

const ACTIVE = ["queued", "identifying", "iterating"];
const PRESETS = [["pid", "PID + FF (fewest iterations in the benchmark)"], ["backstepping", "backstepping"], ["pid-dp", "PID + FF + delta-P"], ["adaptive", "adaptive (paper Eq. 16)"]];
const RESPONSES = [["axle_front_acc", "Front axle target"], ["axle_rear_acc", "Rear axle target"]];
// [name, label, default, unit / hint, attrs]
const SETTINGS = [
  ["band_low_hz", "Band low", 0.5, "Hz: corrected band", {step: "any", min: 0.1}],
  ["band_high_hz", "Band high", 30, "Hz", {step: "any", min: 1}],
  ["alpha", "Gain α", 0.8, "share of the correction per update (0..1]", {step: "any", min: 0.05, max: 1}],
  ["first_level", "First level", 0.5, "first drive = level × Z r (0..1]", {step: "any", min: 0.05, max: 1}],
  ["limit_share", "Limits share", 0.9, "share of the rig's stroke, velocity, acceleration a drive may use", {step: "any", min: 0.1, max: 1}],
  ["rms_target", "RMS error target", 0.05, "stop at this relative RMS error per channel [1]", {step: "any", min: 0.001, max: 1}],
  ["damage_tolerance", "Damage tolerance", 0.1, "stop needs pseudo-damage ratio (k = 5) within 1 ± this; empty: no target", {step: "any", min: 0.01, max: 1}],
  ["max_iterations", "Max. updates", 5, "drive updates after the first drive", {step: 1, min: 0, max: 20}],
  ["identification_s", "Identification", 60, "s of noise per identification run (two runs)", {step: "any", min: 10, max: 600}],
];
const pctOrDash = v => (typeof v === "number" && Number.isFinite(v) ? `${num(100 * v, 3)} %` : "–");

export async function showIterations(view) {
  const [list, recs, rigs] = await Promise.all([api.get("/iterations?limit=200"), api.get("/recordings?limit=200"), api.get("/rigs?limit=200")]);
  const rigName = id => rigs.items.find(r => r.id === id)?.name || `#${id}`;
  view.replaceChildren(el("h2", {}, "Drive iteration"),
    el("p", {class: "muted"}, "Find the actuator drive that makes the rig reproduce a recorded response (axle accelerations): identify the rig's FRF with noise, invert it, correct the drive run by run. Every drive is a queued run on the rig. See docs/drive-iteration.md."),
    section("New drive iteration", await createForm(recs.items, rigs.items)),
    section(`Drive iterations (${list.total})`, table(list.items, [
      ["iteration", r => link("iteration/" + r.id, `#${r.id} ${r.name}`)], ["state", r => stateBadge(r.state)],
      ["progress", r => (ACTIVE.includes(r.state) ? progressBar(r.progress) : "")], ["rig", r => rigName(r.rig_id)],
      ["controller", r => r.controller.kind], ["worst rel. RMS error", r => pctOrDash(r.convergence?.worst_rms_error.at(-1))],
      ["drives", r => r.convergence?.index.length ?? 0], ["outcome", r => r.stop_reason ?? r.message],
      ["final reference", r => (r.final_reference_id ? link("reference/" + r.final_reference_id, "#" + r.final_reference_id) : "–")],
      ["created", r => when(r.created_at)]], {empty: "no drive iterations yet"})));
}

async function createForm(recordings, rigs) {
  const accChannels = async recId => {
    if (!recId) return [];
    const chans = await api.get(`/recordings/${recId}/channels`);
    return chans.filter(c => c.unit === "m/s^2").map(c => c.name);
  };
  const recSelect = select({name: "recording_id"}, recordings.length ? recordings.map(r => [r.id, `#${r.id} ${r.name}`]) : [["", "no recordings: upload one first"]]);
  const mapSelects = RESPONSES.map(([name]) => select({name: "map_" + name}, []));
  const fill = async () => {
    const names = await accChannels(recSelect.value);
    mapSelects.forEach((s, i) => {
      s.replaceChildren(...[["", "(not iterated)"], ...names.map(n => [n, n])].map(([v, t]) => el("option", {value: v}, t)));
      if (names[i]) s.value = names[i];
    });
  };
  recSelect.addEventListener("change", fill);
  await fill();
  const f = form("grid iteration-form", [
    el("fieldset", {}, el("legend", {}, "Target"),
      field("Recording", recSelect, "the field recording holding the target"),
      RESPONSES.map(([name, label], i) => field(label, mapSelects[i], `recording channel replicated as ${name} (m/s², or g converted at upload)`)),
      field("Start", input({name: "start_s", type: "number", step: "any", placeholder: "start of recording"}), "s, recording time (10..600 s of target)"),
      field("End", input({name: "end_s", type: "number", step: "any", placeholder: "end of recording"}), "s")),
    el("fieldset", {}, el("legend", {}, "Rig"),
      field("Rig", select({name: "rig_id"}, rigs.length ? rigs.map(r => [r.id, `#${r.id} ${r.name} (${r.kind === "sim" ? "simulated" : r.kind})`]) : [["", "no rig registered"]])),
      field("Controller", select({name: "controller"}, PRESETS), "the inner loop that plays each drive"),
      field("Name", input({name: "name", placeholder: "optional"}))),
    el("fieldset", {}, el("legend", {}, "Settings"),
      SETTINGS.map(([name, label, value, hint, attrs]) => field(label, input({name, type: "number", value, ...attrs}), hint)))],
  "Start iteration", async data => {
    if (!data.get("rig_id")) throw new Error("no rig: start a worker first (it registers its rig)");
    const channels = {};
    for (const [name] of RESPONSES) if (data.get("map_" + name)) channels[name] = data.get("map_" + name);
    if (!Object.keys(channels).length) throw new Error("map at least one recording channel (in m/s²) to a response channel");
    const settings = {};
    for (const [name] of SETTINGS) {
      const v = numberOrNull(data.get(name));
      if (v !== null || name === "damage_tolerance") settings[name] = v;
    }
    const it = await api.post("/iterations", {recording_id: +data.get("recording_id"), rig_id: +data.get("rig_id"), channels,
      controller: {kind: data.get("controller")}, start_s: numberOrNull(data.get("start_s")), end_s: numberOrNull(data.get("end_s")),
      name: data.get("name") || null, settings});
    location.hash = "iteration/" + it.id;
  });
  f.id = "iteration-form";
  return f;
}

const stepLabel = s => (s.kind === "drive" ? (s.index === 0 ? "first drive (0)" : `update ${s.index}`) : s.kind);

export async function showIteration(view, id) {
  const it = await api.get(`/iterations/${id}`);
  const active = ACTIVE.includes(it.state);
  if (!active) view.dataset.final = "1";
  const s = it.settings;
  const parts = [el("h2", {}, `Drive iteration #${id} `, stateBadge(it.state)),
    el("p", {class: "muted"}, `${it.name} · recording `, link("recording/" + it.recording_id, "#" + it.recording_id),
      ` (${Object.entries(it.channels).map(([r, c]) => `${c} → ${r}`).join(", ")}) · rig #${it.rig_id} · controller ${it.controller.kind}`,
      ` · band ${num(s.band_low_hz)}–${num(s.band_high_hz)} Hz · α ${num(s.alpha)} · first level ${num(s.first_level)} · stop at ${pctOrDash(s.rms_target)} RMS error`,
      s.damage_tolerance != null ? `, damage ratio 1 ± ${num(s.damage_tolerance)}` : "", ` · at most ${s.max_iterations} updates`)];
  if (active) {
    parts.push(el("div", {class: "run-live"}, progressBar(it.progress, `${Math.round(100 * it.progress)} % · ${it.message}`),
      actionButton("ABORT", async () => { await api.post(`/iterations/${id}/abort`); window.dispatchEvent(new HashChangeEvent("hashchange")); }, {cls: "abort", busyLabel: "aborting…"})));
  } else {
    parts.push(el("p", {class: it.state === "completed" ? "" : "warning"}, `${it.state === "completed" ? "Converged" : "Ended"}: ${it.stop_reason ?? it.message}`,
      it.unmet?.length ? ` (not met: ${it.unmet.join("; ")})` : ""));
    // an update shortened to (almost) nothing by the rig's limits is why an iteration stalls: say so
    const last = (it.steps || []).filter(s => s.kind === "drive").at(-1);
    if (it.state !== "completed" && last?.limited_by && last.gain < 0.5) {
      parts.push(el("p", {class: "warning"}, `The last update was held back by the rig's limits (${last.limited_by}): `,
        "the target asks for more than this rig can do within its limits share. Lower the target (a shorter or gentler section), ",
        "raise the limits share, or use a rig with more capacity."));
    }
    if (it.final_reference_id) {
      parts.push(el("p", {}, "Final drive (the best iteration, ", `${it.best_index === 0 ? "the first drive" : "update " + it.best_index}): reference `,
        link("reference/" + it.final_reference_id, "#" + it.final_reference_id), " · ", link("run-new/" + it.final_reference_id, "run it"),
        " (campaigns can use it like any reference)"));
    }
  }
  parts.push(convergence(it), scoresTable(it), stepsTable(it));
  if (it.identification) parts.push(await frfSection(id, it));
  view.replaceChildren(...parts);
}

function convergence(it) {
  const c = it.convergence;
  if (!c || !c.index.length) return section("Convergence", el("p", {class: "muted"}, "no drive played yet"));
  const series = [{label: "worst channel", y: c.worst_rms_error.map(v => 100 * v), width: 2}];
  for (const [name, ys] of Object.entries(c.rms_error)) series.push({label: name, y: ys.map(v => 100 * v), dash: [4, 3]});
  return section("Convergence", linePlot({x: c.index, series, xLabel: "iteration (0 = first drive)", yLabel: "rel. RMS error [%]",
    title: "Relative RMS error per iteration (in the corrected band)", logY: true, points: true, height: 260, integerX: true,
    limits: [{value: 100 * it.settings.rms_target, label: "target"}]}));
}

function scoresTable(it) {
  const rows = [];
  for (const st of it.steps) if (st.kind === "drive" && st.scores) for (const ch of st.scores) rows.push({st, ch});
  const dmg = ch => ch.damage_ratio?.["5"] ?? ch.damage_ratio?.["5.0"];
  return section("Scores per iteration and channel", table(rows, [
    ["iteration", r => stepLabel(r.st)], ["channel", r => r.ch.name], ["rel. RMS error", r => pctOrDash(r.ch.rms_error)],
    ["RMS ratio", r => num(r.ch.rms_ratio, 3)], ["TRAC", r => num(r.ch.trac, 4)], ["damage ratio k=5", r => num(dmg(r.ch), 3)],
    ["peak error", r => pctOrDash(r.ch.peak_error)], ["Sprague-Geers C", r => num(r.ch.sprague_geers?.C, 3)],
    ["gain", r => (r.ch.name === r.st.scores[0].name ? (r.st.gain < 1e-3 ? "0" : num(r.st.gain, 3)) + (r.st.limited_by ? ` (${r.st.limited_by})` : "") : "")]],
  {empty: "no scored iteration yet", cls: "scores"}));
}

function stepsTable(it) {
  return section("Runs", table(it.steps, [
    ["step", st => stepLabel(st)], ["run", st => (st.run_id ? link("run/" + st.run_id, "#" + st.run_id) : "–")],
    ["run state", st => (st.run_state ? stateBadge(st.run_state) : "–")],
    ["reference", st => (st.reference_id ? link("reference/" + st.reference_id, "#" + st.reference_id) : "–")],
    ["noise rms [mm]", st => (st.noise_rms_m ? st.noise_rms_m.map(v => num(1e3 * v, 3)).join(" / ") : "")],
    ["worst rel. RMS error", st => pctOrDash(st.worst_rms_error)]], {empty: "no run queued yet"}));
}

async function frfSection(id, it) {
  let frf;
  try {
    frf = await api.get(`/iterations/${id}/frf`);
  } catch (e) {
    return section("FRF", el("p", {class: "muted"}, e.message));
  }
  const short = {axle_front_acc: "front axle", axle_rear_acc: "rear axle"};
  const pairs = [];
  frf.responses.forEach((r, i) => frf.drives.forEach((d, j) => pairs.push({label: `${short[r] || r} / ${d} actuator`, i, j})));
  const id_ = it.identification;
  return section("FRF (drive displacement → response acceleration)",
    el("p", {class: "muted"}, `H1 from ${id_.n_averages} averages (2 s Hann segments, 50 % overlap), identification noise rms ${id_.noise_rms_m?.map(v => num(1e3 * v, 3)).join(" / ")} mm; re-estimated with every iteration's pair. Lines below coherence ${num(it.settings.min_coherence)} and outside ${num(frf.band_hz[0])}–${num(frf.band_hz[1])} Hz are not corrected.`),
    linePlot({x: frf.frequency_hz, series: pairs.map(p => ({label: p.label, y: frf.magnitude[p.i][p.j]})), xLabel: "f [Hz]",
      yLabel: "|H| [(m/s²)/m]", title: "Magnitude", logX: true, logY: true, height: 260}),
    linePlot({x: frf.frequency_hz, series: pairs.map(p => ({label: p.label, y: frf.phase_deg[p.i][p.j]})), xLabel: "f [Hz]",
      yLabel: "phase [deg]", title: "Phase", logX: true, height: 220, yRange: [-180, 180]}),
    linePlot({x: frf.frequency_hz, series: frf.responses.map((r, i) => ({label: short[r] || r, y: frf.coherence[i]})), xLabel: "f [Hz]",
      yLabel: "coherence [1]", title: "Multiple coherence", logX: true, height: 200, yRange: [0, 1.02],
      limits: [{value: it.settings.min_coherence, label: "min. coherence"}]}));
}
