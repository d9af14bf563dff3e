// RoadLab browser UI: recordings, references, rigs, runs (with abort and reports), campaigns.
// Talks only to this server's REST API; every number is shown with its SI unit.
"use strict";

const view = document.getElementById("view");
const errorBox = document.getElementById("error");

async function api(path, options) {
  const r = await fetch("api" + path, options);
  if (r.status === 204) return null;
  const body = r.headers.get("content-type")?.includes("json") ? await r.json() : await r.text();
  if (!r.ok) throw new Error(`${r.status}: ${typeof body === "object" ? JSON.stringify(body.detail) : body}`);
  return body;
}

function el(tag, attrs, ...children) {
  const e = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs || {})) {
    if (k.startsWith("on")) e.addEventListener(k.slice(2), v); else e.setAttribute(k, v);
  }
  for (const c of children.flat()) e.append(c instanceof Node ? c : document.createTextNode(c ?? ""));
  return e;
}

const fmt = (v, digits = 4) => (typeof v === "number" ? (Number.isInteger(v) ? String(v) : v.toPrecision(digits)) : v ?? "");
const mm = v => (typeof v === "number" ? (v * 1e3).toFixed(3) : "");

function table(rows, columns) {
  return el("table", {},
    el("tr", {}, columns.map(c => el("th", {}, c[0]))),
    rows.map(r => el("tr", {}, columns.map(c => {
      const v = c[1](r);
      return el("td", {class: typeof v === "number" ? "num" : ""}, v instanceof Node ? v : fmt(v));
    }))));
}

function link(hash, text) { return el("a", {href: "#" + hash}, text); }

async function showRecordings() {
  const list = await api("/recordings?limit=200");
  const form = el("form", {class: "inline"},
    el("label", {}, "File ", el("input", {type: "file", name: "file", required: ""})),
    el("label", {}, "Surface ", el("input", {name: "road_surface", placeholder: "cobblestones"})),
    el("label", {}, "Speed [m/s] ", el("input", {name: "speed_m_s", type: "number", step: "any"})),
    el("label", {}, "Tags ", el("input", {name: "tags", placeholder: "proving ground, pass 2"})),
    el("button", {type: "submit"}, "Upload"));
  form.addEventListener("submit", async ev => {
    ev.preventDefault();
    const data = new FormData(form);
    for (const [k, v] of [...data.entries()]) if (v === "") data.delete(k);
    const rec = await api("/recordings", {method: "POST", body: data});
    location.hash = "recording/" + rec.id;
  });
  view.replaceChildren(el("h2", {}, `Recordings (${list.total})`), form,
    table(list.items, [
      ["name", r => link("recording/" + r.id, r.name)], ["surface", r => r.road_surface],
      ["vehicle", r => r.vehicle], ["speed [m/s]", r => r.speed_m_s], ["duration [s]", r => r.duration_s],
      ["format", r => r.format], ["tags", r => (r.tags || []).join(", ")], ["created", r => r.created_at]]));
}

async function showRecording(id) {
  const rec = await api(`/recordings/${id}`);
  const flags = Object.entries(rec.quality || {}).filter(([, v]) => v === true || (Array.isArray(v) && v.length));
  const plots = el("div");
  view.replaceChildren(
    el("h2", {}, rec.name), el("p", {class: "muted"},
      `${rec.format} · ${rec.original_filename} · sha256 ${rec.sha256.slice(0, 12)}… · ${fmt(rec.duration_s)} s`),
    el("div", {class: "flags"}, flags.map(([k]) => el("span", {}, k))),
    table(rec.channels, [
      ["channel", c => c.name], ["unit", c => c.unit], ["original unit", c => c.original_unit],
      ["rate [Hz]", c => c.sample_rate_hz], ["samples", c => c.n_samples], ["uniform", c => String(c.uniform)],
      ["min", c => c.stats.min], ["max", c => c.stats.max], ["std", c => c.stats.std],
      ["", c => el("a", {href: `api/recordings/${id}/export?format=csv`}, "CSV")]]),
    el("p", {}, el("a", {href: `api/recordings/${id}/export?format=rpc3`}, "Export RPC III"), " · ",
      el("a", {href: `#fits/${id}`}, "Fits")),
    plots, el("h3", {}, "Quality"), el("pre", {}, JSON.stringify(rec.quality, null, 2)));
  for (const c of rec.channels) {
    const s = await api(`/recordings/${id}/channels/${encodeURIComponent(c.name)}/samples?max_points=2000`);
    plots.append(el("h4", {}, c.name), linePlot(
      [{x: s.t, y: s.max, label: "max"}, {x: s.t, y: s.min, label: "min"}],
      {xLabel: "t [s]", yLabel: `${c.name} [${s.unit}]`, height: 180}));
  }
}

async function showFits(recordingId) {
  const rec = await api(`/recordings/${recordingId}`);
  const fits = await api(`/recordings/${recordingId}/fits`);
  const form = el("form", {class: "inline"},
    el("label", {}, "Channel ", el("select", {name: "channel"}, rec.channels.map(c => el("option", {}, c.name)))),
    el("label", {}, "Start [s] ", el("input", {name: "start_s", type: "number", step: "any", value: "0"})),
    el("label", {}, "End [s] ", el("input", {name: "end_s", type: "number", step: "any", value: "10"})),
    el("label", {}, "K ", el("input", {name: "k", type: "number", value: "72"})),
    el("button", {type: "submit"}, "Fit"));
  form.addEventListener("submit", async ev => {
    ev.preventDefault();
    const d = Object.fromEntries(new FormData(form));
    const body = {channel: d.channel, start_s: +d.start_s, end_s: +d.end_s, k: +d.k};
    const fit = await api(`/recordings/${recordingId}/fits`, {method: "POST",
      headers: {"content-type": "application/json"}, body: JSON.stringify(body)});
    location.hash = "fit/" + fit.id;
  });
  const items = fits.items || fits;
  view.replaceChildren(el("h2", {}, `Fits of ${rec.name}`), form, table(items, [
    ["fit", f => link("fit/" + f.id, "#" + f.id)], ["channel", f => f.channel_name ?? f.channel],
    ["R²", f => f.r2 ?? f.metrics?.r2], ["RMSE", f => f.rmse ?? f.metrics?.rmse],
    ["MAE", f => f.mae ?? f.metrics?.mae]]));
}

async function showFit(id) {
  const fit = await api(`/fits/${id}?include=overlay`);
  const u = fit.unit;
  const parts = [el("h2", {}, `Fit #${id}: ${fit.channel_name}`), el("p", {}, link("fits/" + fit.recording_id, "all fits of this recording")),
    table([fit], [["R² [-]", f => f.r2], [`RMSE [${u}]`, f => f.rmse], [`MAE [${u}]`, f => f.mae],
      ["K", f => f.k], ["method", f => f.method + (f.segmented ? ", segmented" : "")],
      ["window [s]", f => `${fmt(f.start_s)} – ${fmt(f.end_s)}`], ["band [Hz]", f => (f.parameters.band_hz || []).join(" – ")],
      ["rate [Hz]", f => f.sample_rate_hz], ["fit time [s]", f => f.seconds]])];
  const ov = fit.overlay;
  if (ov) parts.push(el("h3", {}, "Measured vs fitted"), linePlot(
    [{x: ov.t_s ?? ov.t, y: ov.measured, label: "measured"}, {x: ov.t_s ?? ov.t, y: ov.fitted, label: "fitted"}],
    {xLabel: "t [s]", yLabel: "a [m/s²]"}));
  const sp = fit.spectrum;
  if (sp) parts.push(el("h3", {}, "Amplitude spectrum"), linePlot(
    [{x: sp.frequencies_hz, y: sp.measured, label: "measured"}, {x: sp.frequencies_hz, y: sp.fitted, label: "fitted"}],
    {xLabel: "f [Hz]", yLabel: "amplitude [m/s²]", logY: true}));
  if (fit.r2_vs_k) parts.push(el("h3", {}, "R² vs number of frequencies"), linePlot(
    [{x: fit.r2_vs_k.map((_, i) => i + 1), y: fit.r2_vs_k, label: "R²"}], {xLabel: "K", yLabel: "R² [-]"}));
  if (!fit.segmented && fit.frequencies_hz) parts.push(el("h3", {}, "Coefficients (Eq. 1: A cos + B sin)"), table(
    fit.frequencies_hz.map((f, i) => ({f, a: fit.cos[i], b: fit.sin[i]})).sort((p, q) => p.f - q.f),
    [["f [Hz]", r => r.f], [`A (cos) [${u}]`, r => r.a], [`B (sin) [${u}]`, r => r.b], [`amplitude [${u}]`, r => Math.hypot(r.a, r.b)]]));
  view.replaceChildren(...parts);
}

async function showReferences() {
  const list = await api("/references?limit=200");
  view.replaceChildren(el("h2", {}, "References"), table(list.items, [
    ["id", r => r.id], ["name", r => r.name], ["duration [s]", r => r.duration_s],
    ["scale [-]", r => r.usage?.scale], ["limited by", r => r.usage?.scale_limited_by ?? ""],
    ["rear delay [s]", r => r.rear_delay_s]]));
}

async function showRigs() {
  const list = await api("/rigs?limit=200");
  view.replaceChildren(el("h2", {}, "Rigs"), table(list.items, [
    ["id", r => r.id], ["name", r => r.name], ["kind", r => r.kind], ["busy", r => String(r.busy ?? "")],
    ["stroke [mm]", r => mm(r.geometry?.stroke_m)], ["wheelbase [m]", r => r.geometry?.wheelbase_m]]));
}

function stateCell(state) { return el("span", {class: "state-" + state}, state); }

async function showRuns() {
  const list = await api("/runs?limit=200");
  view.replaceChildren(el("h2", {}, `Runs (${list.total})`), table(list.items, [
    ["run", r => link("run/" + r.id, "#" + r.id)], ["state", r => stateCell(r.state)],
    ["rig", r => r.rig_id], ["controller", r => r.controller?.kind], ["campaign", r => r.campaign_id],
    ["progress [%]", r => (r.progress ? Math.round(100 * r.progress.fraction) : "")],
    ["reason", r => r.terminal_reason]]));
}

async function showRun(id) {
  const run = await api(`/runs/${id}`);
  const abort = el("button", {class: "abort", onclick: async () => { await api(`/runs/${id}/abort`, {method: "POST"}); route(); }}, "ABORT");
  const parts = [el("h2", {}, `Run #${id} `, stateCell(run.state)),
    ["queued", "claimed", "running"].includes(run.state) ? abort : "",
    el("p", {}, run.terminal_reason || ""),
    run.progress ? el("p", {}, `progress ${Math.round(100 * run.progress.fraction)} %, elapsed ${fmt(run.progress.elapsed_s)} s, ETA ${fmt(run.progress.eta_s)} s`) : ""];
  if (run.has_result) {
    const rep = await api(`/runs/${id}/report`);
    const acts = rep.actuators || {};
    parts.push(el("h3", {}, "Tracking (paper Table 3)"), table(Object.entries(acts), [
      ["actuator", ([k]) => k], ["RMSE [mm]", ([, a]) => mm(a.rmse_m)], ["max |e| [mm]", ([, a]) => mm(a.max_error_m)],
      ["std(e) [mm]", ([, a]) => mm(a.std_error_m)], ["u_rms [V]", ([, a]) => a.u_rms_v],
      ["relative RMSE [-]", ([, a]) => a.relative_rmse]]),
    el("p", {}, el("a", {href: `api/runs/${id}/channels?format=csv`}, "channels CSV"), " · ",
      el("a", {href: `api/runs/${id}/channels?format=rpc3`}, "channels RPC III")),
    el("h3", {}, "Safety events"), el("pre", {}, JSON.stringify(rep.safety_events ?? [], null, 2)));
    for (const [name, a] of Object.entries(acts)) {
      const sp = a.spectra, fr = a.frequency_response;
      if (sp) parts.push(el("h4", {}, `${name}: reference vs measured PSD`), linePlot(
        [{x: sp.frequency_hz, y: sp.reference_psd_m2_hz, label: "reference"}, {x: sp.frequency_hz, y: sp.measured_psd_m2_hz, label: "measured"}],
        {xLabel: "f [Hz]", yLabel: "PSD [m²/Hz]", logY: true, height: 200}));
      // Only where the reference excites the rig (coherence >= 0.8) is the ratio meaningful.
      const ok = i => fr.coherence[i] >= 0.8;
      if (fr) parts.push(el("h4", {}, `${name}: tracking amplitude ratio and phase (coherence ≥ 0.8)`),
        linePlot([{x: fr.frequency_hz, y: fr.amplitude_ratio.map((v, i) => (ok(i) ? v : NaN)), label: "amplitude ratio [-]"}], {xLabel: "f [Hz]", yLabel: "|X/Xr| [-]", height: 160}),
        linePlot([{x: fr.frequency_hz, y: fr.phase_deg.map((v, i) => (ok(i) ? v : NaN)), label: "phase [deg]"}], {xLabel: "f [Hz]", yLabel: "phase [deg]", height: 160}));
    }
    const pe = rep.parameter_estimates;
    if (pe && pe.names && pe.names.length) {
      for (const name of Object.keys(pe.estimates || {})) parts.push(el("h4", {}, `${name}: parameter estimates (estimate / nominal)`),
        linePlot(pe.names.map(n => ({x: pe.t_s, y: pe.estimates[name][n], label: n})), {xLabel: "t [s]", yLabel: "θ [-]", height: 180}));
    }
    parts.push(
    el("h3", {}, "Report (JSON)"), el("a", {href: `api/runs/${id}/report`}, "full report"));
  }
  view.replaceChildren(...parts);
}

async function showCampaigns() {
  const list = await api("/campaigns?limit=200");
  const act = (c, what) => el("button", {onclick: async () => { await api(`/campaigns/${c.id}/${what}`, {method: "POST"}); route(); }}, what);
  view.replaceChildren(el("h2", {}, "Campaigns"), table(list.items, [
    ["id", c => c.id], ["name", c => c.name], ["state", c => stateCell(c.state)],
    ["progress [%]", c => (c.progress ? Math.round(100 * (c.progress.fraction ?? 0)) : "")],
    ["reason", c => c.pause_reason ?? ""],
    ["", c => el("span", {}, act(c, "pause"), act(c, "resume"), act(c, "cancel"),
      el("a", {href: `api/campaigns/${c.id}/report`}, " report"))]]));
}

async function route() {
  errorBox.hidden = true;
  const [page, arg] = (location.hash.slice(1) || "recordings").split("/");
  const pages = {recordings: showRecordings, recording: showRecording, fits: showFits, fit: showFit,
    references: showReferences, rigs: showRigs, runs: showRuns, run: showRun, campaigns: showCampaigns};
  try { await (pages[page] || showRecordings)(arg); } catch (e) { errorBox.textContent = e.message; errorBox.hidden = false; }
}

window.addEventListener("hashchange", route);
window.addEventListener("error", e => { errorBox.textContent = e.message; errorBox.hidden = false; });
api("/health").then(h => { document.getElementById("health").textContent = `${h.status} · v${h.version} · ${h.database}`; });
route();
setInterval(() => { if (/^#(runs|run\/|campaigns)/.test(location.hash)) route(); }, 3000);
