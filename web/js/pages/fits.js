// Fits: fit a channel window (as a job when the server runs it as one), list, one fit with plots.
"use strict";

import {api, cancelJob, followJob, jobIdOf, request} from "../api.js";
import {el, field, form, input, link, num, numberOrNull, progressBar, section, select, table, when} from "../ui.js";
import {linePlot} from "../plots.js";

// Show a job's progress (fraction, ETA) with a cancel button inside `holder`.
export function jobProgress(holder, jobId) {
  const cancel = el("button", {type: "button", class: "small"}, "cancel");
  cancel.addEventListener("click", () => cancelJob(jobId).catch(() => {}));
  return job => {
    // an ended job leaves nothing behind: its outcome is the page it opens, or the error shown
    if (["succeeded", "failed", "cancelled"].includes(job.state)) { holder.replaceChildren(); return; }
    const p = job.progress ?? 0;
    const eta = job.eta_s != null ? `, about ${num(job.eta_s, 2)} s left` : "";
    const what = job.message ? ` · ${job.message}` : "";
    holder.replaceChildren(progressBar(p, `${job.state} ${Math.round(100 * p)} %${eta}${what}`), cancel);
  };
}

function fitForm(rec) {
  const duration = rec.duration_s || 10;
  const jobBox = el("div", {class: "job"});
  const f = form("grid fit-form", [
    el("fieldset", {}, el("legend", {}, "Window"),
      field("Channel", select({name: "channel"}, rec.channels.map(c => [c.name, `${c.name} [${c.unit || "unit unknown"}]`]))),
      field("Start", input({name: "start_s", type: "number", step: "any", value: 0, min: 0}), "s from the first sample"),
      field("End", input({name: "end_s", type: "number", step: "any", value: +Math.min(duration, 10).toFixed(3)}), `s (the record is ${num(duration, 5)} s long)`)),
    el("fieldset", {}, el("legend", {}, "Model"),
      field("Frequencies K", input({name: "k", type: "number", value: 72, min: 1, max: 5000}), "the paper uses 72"),
      field("Band low", input({name: "band_lo", type: "number", step: "any", value: 0.5}), "Hz"),
      field("Band high", input({name: "band_hi", type: "number", step: "any", value: 25}), "Hz"),
      field("Method", select({name: "method"}, [["estimated", "estimated frequencies"], ["fft-bins", "FFT bins"]])),
      el("label", {class: "check"}, input({type: "checkbox", name: "segmented", value: "1"}), " segmented (long records: overlapping windows)")),
    jobBox,
  ], "Fit", async data => {
    const body = {channel: data.get("channel"), start_s: numberOrNull(data.get("start_s")), end_s: numberOrNull(data.get("end_s")),
      k: numberOrNull(data.get("k")), method: data.get("method"), segmented: !!data.get("segmented")};
    const lo = numberOrNull(data.get("band_lo")), hi = numberOrNull(data.get("band_hi"));
    body.band_hz = lo == null && hi == null ? null : [lo, hi];
    let fit = await request(`/recordings/${rec.id}/fits?async=true`, {method: "POST", json: body});
    const job = jobIdOf(fit);
    if (job != null) fit = await followJob(job, jobProgress(jobBox, job));
    location.hash = "fit/" + (fit.id ?? fit.fit_id);
  });
  f.id = "fit-form";
  return f;
}

const staleBadge = f => (f.stale ? el("span", {class: "badge warn", title: f.stale.reason}, "stale: unit changed") : "");

export async function showFits(view, recordingId) {
  const [rec, fits] = await Promise.all([api.get(`/recordings/${recordingId}`), api.get(`/recordings/${recordingId}/fits?limit=200`)]);
  const unitOf = name => rec.channels.find(c => c.name === name)?.unit || "";
  view.replaceChildren(el("h2", {}, "Fits of ", link("recording/" + rec.id, rec.name)),
    section("Fit a window (Eq. 1: sum of K cosines and sines of the acceleration)", fitForm(rec)),
    section("Fits", table(fits.items, [
      ["fit", f => link("fit/" + f.id, "#" + f.id)], ["channel", f => f.channel_name],
      ["window [s]", f => `${num(f.start_s)} – ${num(f.end_s)}`], ["K", f => f.k],
      ["R² [-]", f => f.r2], ["RMSE", f => `${num(f.rmse)} ${f.unit || unitOf(f.channel_name)}`],
      ["MAE", f => `${num(f.mae)} ${f.unit || unitOf(f.channel_name)}`], ["fit time [s]", f => f.seconds],
      ["", f => staleBadge(f)], ["", f => link("reference-new/" + f.id, "build reference →")]],
    {empty: "no fits yet"})));
}

export async function showFit(view, id) {
  const fit = await api.get(`/fits/${id}?include=overlay`);
  const u = fit.unit || "unit unknown";
  const p = fit.parameters || {};
  const parts = [el("h2", {}, `Fit #${id}: ${fit.channel_name}`),
    el("p", {}, link("fits/" + fit.recording_id, "← all fits of this recording"), " · ",
      link("reference-new/" + fit.id, "Build a reference from this fit →")),
    fit.stale ? el("p", {class: "warning"}, fit.stale.reason) : "",
    p.interpolated_to_uniform ? el("p", {class: "warning"}, "The channel's time base was irregular: it was interpolated to a uniform grid for this fit.") : "",
    table([fit], [["R² [-]", f => f.r2], [`RMSE [${u}]`, f => f.rmse], [`MAE [${u}]`, f => f.mae],
      ["K", f => f.k], ["method", f => f.method + (f.segmented ? ", segmented" : "")],
      ["window [s]", f => `${num(f.start_s)} – ${num(f.end_s)}`], ["band [Hz]", f => (p.band_hz || []).join(" – ") || "full"],
      ["rate [Hz]", f => f.sample_rate_hz], ["fit time [s]", f => f.seconds], ["made", f => when(f.created_at)]])];
  const ov = fit.overlay;
  if (ov) parts.push(section("Measured vs fitted", linePlot({x: ov.t_s, series: [
    {label: "measured", y: ov.measured}, {label: "fitted", y: ov.fitted, color: "#d2691e"}],
  xLabel: "t [s]", yLabel: `a [${u}]`, height: 260, widen: true})));
  const sp = fit.spectrum;
  if (sp && sp.frequencies_hz) parts.push(section("Amplitude spectrum", linePlot({x: sp.frequencies_hz, series: [
    {label: "measured", y: sp.measured}, {label: "fitted", y: sp.fitted, color: "#d2691e"},
    {label: "residual (measured − fitted)", y: sp.residual, color: "#5f6368"}],
  xLabel: "f [Hz]", yLabel: `amplitude [${u}]`, logY: true, height: 260}),
  el("p", {class: "hint"}, `resolution ${num(sp.resolution_hz)} Hz; each point is the largest of ${sp.decimation} bins`)));
  if (fit.r2_vs_k) parts.push(section("R² against the number of frequencies", linePlot({x: fit.r2_vs_k.map((_, i) => i + 1),
    series: [{label: "R²", y: fit.r2_vs_k}], xLabel: "K [-]", yLabel: "R² [-]", height: 200})));
  if (!fit.segmented && fit.coefficients?.length) {
    const rows = [...fit.coefficients].sort((a, b) => a.frequency_hz - b.frequency_hz);
    // a long table (K = 72 rows) folded by default: the plots above are what is judged first
    parts.push(section("Coefficients (Eq. 1: A cos + B sin)", el("details", {class: "coefficients"},
      el("summary", {}, `${rows.length} frequencies, ${num(rows[0].frequency_hz)}–${num(rows[rows.length - 1].frequency_hz)} Hz: show the table`),
      table(rows, [["f [Hz]", r => r.frequency_hz],
        [`A (cos) [${u}]`, r => r.cos], [`B (sin) [${u}]`, r => r.sin], [`amplitude [${u}]`, r => r.amplitude ?? Math.hypot(r.cos, r.sin)],
        ["displacement amplitude [mm]", r => (r.displacement_amplitude != null ? r.displacement_amplitude * 1e3 : null)]]))));
  }
  view.replaceChildren(...parts);
}
