// Runs: list, creation (reference, rig, controller preset), one run (progress, live RMSE, live
// view link, abort, report with plots, downloads), rigs.
"use strict";

import {api, request} from "../api.js";
import {actionButton, duration, el, errorBox, eventText, field, form, input, link, mm, num, progressBar, section, select, stateBadge, table, when} from "../ui.js";
import {linePlot} from "../plots.js";
import {health} from "../app-state.js";

const PRESETS = [["backstepping", "backstepping (default: best on held-out rigs, no limit cycle there)"], ["pid", "PID + FF"], ["pid-dp", "PID + FF + delta-P"], ["adaptive", "adaptive (paper Eq. 16)"]];
const ACTIVE = ["queued", "claimed", "running"];

export async function showRigs(view) {
  const list = await api.get("/rigs?limit=200");
  view.replaceChildren(el("h2", {}, "Rigs"), section(`Rigs (${list.total})`, table(list.items, [
    ["rig", r => `#${r.id} ${r.name}`], ["kind", r => (r.kind === "sim" ? "simulated" : r.kind === "udp" ? "real (UDP link)" : r.kind)],
    ["busy", r => (r.utilisation ? (r.utilisation.busy ? el("span", {}, "busy with ", link("run/" + r.utilisation.current_run_id, "run #" + r.utilisation.current_run_id)) : "idle") : "–")],
    ["queued runs", r => r.utilisation?.queued_runs ?? "–"], ["workers seen", r => r.utilisation?.workers_seen_recently ?? "–"],
    ["completed runs", r => r.utilisation?.completed_runs ?? "–"], ["run time [h]", r => r.utilisation?.run_hours ?? "–"],
    ["stroke [mm]", r => mm(r.geometry?.stroke_m)], ["wheelbase [m]", r => r.geometry?.wheelbase_m],
    ["v max [m/s]", r => r.limits?.max_velocity_m_s], ["a max [m/s²]", r => r.limits?.max_acceleration_m_s2]],
  {empty: "no rigs: a worker registers its rig when it starts (roadlab worker --rig sim)"})));
}

export async function showRuns(view) {
  const [list, rigs] = await Promise.all([api.get("/runs?limit=200"), api.get("/rigs?limit=200")]);
  const rigName = id => rigs.items.find(r => r.id === id)?.name || `#${id}`;
  view.replaceChildren(el("h2", {}, "Runs"), el("p", {}, "Start a run from a ", link("references", "reference"), " (“run it”)."),
    section(`Runs (${list.total})`, table(list.items, [
      ["run", r => link("run/" + r.id, "#" + r.id)], ["state", r => stateBadge(r.state)], ["rig", r => rigName(r.rig_id)],
      ["reference", r => link("reference/" + r.reference_id, "#" + r.reference_id)], ["controller", r => r.controller?.kind],
      ["campaign", r => (r.campaign_id ? link("campaigns", "#" + r.campaign_id) : "")],
      ["progress", r => (ACTIVE.includes(r.state) && r.progress ? progressBar(r.progress.fraction) : r.state === "completed" ? "100 %" : "")],
      ["duration", r => duration(r.reference_duration_s)], ["reason", r => r.terminal_reason ?? ""], ["created", r => when(r.timestamps.created_at)]],
    {empty: "no runs yet"})));
}

export async function showRunBuilder(view, referenceId) {
  const [refs, rigs] = await Promise.all([api.get("/references?limit=200"), api.get("/rigs?limit=200")]);
  const f = form("grid run-form", [el("fieldset", {}, el("legend", {}, "Run"),
    field("Reference", select({name: "reference_id"}, refs.items.map(r => [r.id, `#${r.id} ${r.name} (${num(r.duration_s, 4)} s)`, String(r.id) === String(referenceId)]))),
    field("Rig", select({name: "rig_id"}, rigs.items.length ? rigs.items.map(r => [r.id, `#${r.id} ${r.name} — ${r.utilisation?.busy ? "busy" : "idle"}, ${r.utilisation?.workers_seen_recently ?? 0} worker(s)`]) : [["", "no rig registered"]])),
    field("Controller preset", select({name: "controller"}, PRESETS)),
    field("Priority", input({name: "priority", type: "number", value: 0, min: -1000, max: 1000}), "higher runs first"))],
  "Queue run", async data => {
    if (!data.get("rig_id")) throw new Error("no rig: start a worker first (it registers its rig)");
    const run = await api.post("/runs", {reference_id: +data.get("reference_id"), rig_id: +data.get("rig_id"),
      controller: {kind: data.get("controller")}, priority: +data.get("priority") || 0});
    location.hash = "run/" + run.id;
  });
  f.id = "run-form";
  // pre-flight summary of the chosen reference: what it asks of the rig, before anything moves
  const pre = el("p", {class: "preflight"});
  const showPre = () => {
    const r = refs.items.find(x => String(x.id) === f.querySelector("[name=reference_id]").value);
    const u = r?.usage;
    pre.textContent = u ? `Pre-flight: ${num(r.duration_s, 4)} s with ${num(u.fade_s)} s fades; stroke ${num(u.excursion_pct, 3)} %, ` +
      `velocity ${num(u.velocity_pct, 3)} %, acceleration ${num(u.acceleration_pct, 3)} % of the limits it was shaped for; ` +
      `scale ${num(u.scale)}${u.scale_limited_by ? " (limited by " + u.scale_limited_by.replace("_", " ") + ")" : ""}.` : "";
  };
  f.querySelector("[name=reference_id]").addEventListener("change", showPre);
  showPre();
  f.querySelector("fieldset").append(pre);
  view.replaceChildren(el("h2", {}, "Start a run"),
    el("p", {class: "hint"}, "The run is queued; the rig's worker claims it, checks it again (pre-flight) and fades in. A run on a physical rig never starts without its worker and operator."),
    section("New run", f));
}

function liveViewLink() {
  const port = health.live_view_port;
  const url = `${location.protocol}//${location.hostname}:${port || 8080}/`;
  return el("a", {href: url, target: "_blank", rel: "noopener", id: "live-view-link"}, `Open the worker's live 3D view (${url})`);
}

function liveMetrics(run) {
  const m = run.progress?.metrics || {};
  const rows = ["front", "rear"].filter(k => m[k]).map(k => ({k, ...m[k]}));
  if (!rows.length) return el("p", {class: "muted"}, "no live metrics yet");
  return table(rows, [["actuator", r => r.k], ["RMSE so far [mm]", r => mm(r.rmse_m)], ["max |e| [mm]", r => mm(r.max_error_m)], ["u rms [V]", r => r.u_rms_v]]);
}

function downloadLink(href, text) {
  // fetch first so a refusal (e.g. non-finite samples) is shown here in words, not as a raw page
  const box = errorBox();
  const a = el("a", {href, class: "button"}, text);
  a.addEventListener("click", async ev => {
    ev.preventDefault(); box.clear();
    const r = await fetch(href);
    if (!r.ok) { const b = await r.json().catch(() => ({})); box.show(new Error(typeof b.detail === "string" ? b.detail : `download refused (${r.status})`)); return; }
    const name = (r.headers.get("content-disposition") || "").match(/filename="?([^";]+)/)?.[1] || "download";
    const tmp = el("a", {href: URL.createObjectURL(await r.blob()), download: name});
    document.body.append(tmp); tmp.click(); tmp.remove();
  });
  return el("span", {class: "action"}, a, box);
}

async function reportParts(id, run) {
  const rep = await api.get(`/runs/${id}/report`);
  const parts = [];
  const acts = rep.actuators || {};
  parts.push(section("Tracking (paper Table 3)", table(Object.entries(acts), [
    ["actuator", ([k]) => k], ["RMSE [mm]", ([, a]) => mm(a.rmse_m)], ["max |e| [mm]", ([, a]) => mm(a.max_error_m)],
    ["std(e) [mm]", ([, a]) => mm(a.std_error_m)], ["mean e [mm]", ([, a]) => mm(a.mean_error_m)], ["u rms [V]", ([, a]) => a.u_rms_v],
    ["relative RMSE [-]", ([, a]) => a.relative_rmse]], {empty: "no tracking metrics"}),
  ...(rep.notes || []).map(n => el("p", {class: "warning"}, n)),
  el("div", {class: "actions"}, downloadLink(`api/runs/${id}/channels?format=csv`, "Download channels (CSV)"), " ",
    downloadLink(`api/runs/${id}/channels?format=rpc3`, "Download channels (RPC III)"), " ",
    el("a", {href: `api/runs/${id}/report`, target: "_blank"}, "full report (JSON)"))));
  const events = rep.safety_events || [];
  parts.push(section("Safety events", events.length ? el("ul", {class: "events"}, events.map(e => el("li", {}, eventText(e)))) : el("p", {class: "muted"}, "none: the supervisor did not trip")));
  for (const [name, a] of Object.entries(acts)) {
    const sp = a.spectra, fr = a.frequency_response;
    const plots = [];
    if (sp) plots.push(linePlot({title: `${name}: reference and measured PSD`, x: sp.frequency_hz, series: [
      {label: "reference", y: sp.reference_psd_m2_hz}, {label: "measured", y: sp.measured_psd_m2_hz, color: "#d2691e"}],
    xLabel: "f [Hz]", yLabel: "PSD [m²/Hz]", logY: true, height: 220}));
    if (fr) {
      // A ratio means something only where the reference excites the rig: coherence >= 0.8 and the
      // reference PSD within 40 dB of its peak (a short, aborted run has "coherent" noise elsewhere).
      const refAt = f => {
        if (!sp) return Infinity;
        let k = 0;
        while (k + 1 < sp.frequency_hz.length && Math.abs(sp.frequency_hz[k + 1] - f) <= Math.abs(sp.frequency_hz[k] - f)) k++;
        return sp.reference_psd_m2_hz[k];
      };
      const peak = sp ? Math.max(...sp.reference_psd_m2_hz.filter(Number.isFinite)) : 0;
      const ok = fr.coherence.map((c, i) => c >= 0.8 && refAt(fr.frequency_hz[i]) >= 1e-4 * peak);
      const n = ok.filter(Boolean).length;
      plots.push(linePlot({title: `${name}: amplitude ratio |X/Xr| where the reference excites the rig (coherence ≥ 0.8, ${n} of ${ok.length} points)`, x: fr.frequency_hz,
        series: [{label: "|X/Xr|", y: fr.amplitude_ratio.map((v, i) => (ok[i] ? v : null))}], xLabel: "f [Hz]", yLabel: "ratio [-]", height: 180, points: true,
        emptyText: "no frequency where the reference excites the rig coherently"}),
      linePlot({title: `${name}: phase at the same points`, x: fr.frequency_hz,
        series: [{label: "phase", y: fr.phase_deg.map((v, i) => (ok[i] ? v : null)), color: "#8e24aa"}], xLabel: "f [Hz]", yLabel: "phase [deg]", height: 180, points: true,
        emptyText: "no coherent frequency"}));
    }
    if (plots.length) parts.push(section(`${name} actuator in frequency`, ...plots));
  }
  const pe = rep.parameter_estimates;
  if (pe && pe.names && pe.names.length) {
    // a fixed-gain law (pid, backstepping) leaves every estimate at its nominal value: say so instead of flat lines
    const adapts = Object.values(pe.estimates || {}).some(byName =>
      Object.values(byName).some(ys => ys.some(y => y !== null && Math.abs(y - ys[0]) > 1e-9)));
    const plots = adapts
      ? Object.keys(pe.estimates || {}).map(name => linePlot({title: `${name}: adaptive parameter estimates (estimate / nominal)`, x: pe.t_s,
        series: pe.names.map(n => ({label: n, y: pe.estimates[name][n]})), xLabel: "t [s]", yLabel: "θ / θ nominal [-]", height: 200, widen: true}))
      : [el("p", {class: "muted"}, `This controller (${run.controller.kind}) does not adapt: its parameter estimates stay at their nominal values.`)];
    parts.push(section("Parameter estimates", ...plots));
  }
  return parts;
}

const rigNames = new Map();  // rig id -> name (the run page refreshes every second: ask once)
async function rigName(rigId) {
  if (!rigNames.has(rigId)) {
    const rig = await api.get(`/rigs/${rigId}`).catch(() => null);
    if (!rig) return `#${rigId}`;
    rigNames.set(rigId, `${rig.name} (#${rigId}, ${rig.kind})`);
  }
  return rigNames.get(rigId);
}

export async function showRun(view, id) {
  const run = await request(`/runs/${id}`);
  const rig = await rigName(run.rig_id);
  const active = ACTIVE.includes(run.state);
  if (!active && run.has_result) view.dataset.final = "1";  // the report no longer changes
  const p = run.progress;
  const head = [el("h2", {}, `Run #${id} `, stateBadge(run.state)),
    el("p", {class: "muted"}, `reference `, link("reference/" + run.reference_id, "#" + run.reference_id), ` (${duration(run.reference_duration_s)}) on rig ${rig} · controller ${run.controller.kind} · attempt ${run.attempt}`,
      run.campaign_id ? [" · campaign ", link("campaigns", "#" + run.campaign_id)] : "")];
  if (active) {
    head.push(el("div", {class: "run-live"},
      progressBar(p?.fraction ?? 0, p ? `${Math.round(100 * p.fraction)} % · ${duration(p.elapsed_s)} elapsed · ${p.eta_s != null ? duration(p.eta_s) + " left" : "ETA unknown"}` : run.state === "queued" ? "waiting for the rig's worker" : "starting"),
      actionButton("ABORT", async () => { await api.post(`/runs/${id}/abort`); window.dispatchEvent(new HashChangeEvent("hashchange")); }, {cls: "abort", busyLabel: "aborting…"}),
      run.abort_requested ? el("p", {class: "warning"}, "abort requested: the worker fades the rig out") : ""),
    section("Live", liveMetrics(run), el("p", {}, liveViewLink())));
  } else {
    if (run.terminal_reason) head.push(el("p", {class: run.state === "completed" ? "" : "warning"}, run.terminal_reason));
    head.push(el("p", {}, liveViewLink(), el("span", {class: "muted"}, " (replays this run when chosen there)")));
  }
  const trace = (section("Traceability", table([run.traceability], [["recording", t => (t.recording_id ? link("recording/" + t.recording_id, "#" + t.recording_id) : "–")],
    ["fit", t => (t.fit_id ? link("fit/" + t.fit_id, "#" + t.fit_id) : "–")], ["controller", t => t.controller_kind],
    ["server", t => t.server_version], ["worker", t => t.worker_software_version || "–"],
    ["started", () => when(run.timestamps.started_at)], ["finished", () => when(run.timestamps.finished_at)]])));
  const parts = [...head];
  if (run.has_result) parts.push(...await reportParts(id, run));
  parts.push(trace);
  view.replaceChildren(...parts);
}
