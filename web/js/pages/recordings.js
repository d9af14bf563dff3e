// Recordings: list, upload (drag and drop, progress, units, time column, rate, resample), one recording.
"use strict";

import {api, followJob, jobIdOf, request, upload} from "../api.js";
import {jobProgress} from "./fits.js";
import {actionButton, el, errorBox, field, fileSize, flagBadge, flagWords, form, input, link, num, progressBar, section, select, table, when, withUnit} from "../ui.js";
import {envelopePlot, prettyUnit} from "../plots.js";

const QUANTITY = {"m/s^2": "a", "m/s": "v", m: "x", N: "F", Pa: "p", rad: "angle", "rad/s": "ω", V: "U"};
const axisLabel = unit => (unit ? `${QUANTITY[unit] || "value"} [${prettyUnit(unit)}]` : "value [unit unknown]");

// Flags about the file's own time base: on a resampled recording they describe the original.
const ORIGINAL_TIME_FLAGS = ["irregular_time", "gaps", "duplicate_timestamps"];

const FORMATS = ".csv,.tsv,.txt,.rsp,.tim,.drv,.rpc,.rpc3,.mf4,.mdf,.mat";

function uploadForm() {
  const fileInput = input({type: "file", name: "file", accept: FORMATS, id: "upload-file"});
  const chosen = el("span", {class: "muted", id: "upload-chosen"}, "no file chosen");
  const drop = el("div", {class: "dropzone", id: "dropzone", tabindex: 0},
    el("strong", {}, "Drop a recording here"), " or ", el("label", {class: "linklike", for: "upload-file"}, "choose a file"),
    el("div", {class: "muted"}, "CSV / TSV (header units like az [g]), RPC III (.rsp), MDF4 (.mf4), MATLAB (.mat)"), chosen, fileInput);
  let dropped = null;
  const show = f => { chosen.textContent = f ? `${f.name} · ${fileSize(f.size)}` : "no file chosen"; };
  fileInput.addEventListener("change", () => { dropped = null; show(fileInput.files[0]); });
  for (const ev of ["dragenter", "dragover"]) drop.addEventListener(ev, e => { e.preventDefault(); drop.classList.add("over"); });
  for (const ev of ["dragleave", "drop"]) drop.addEventListener(ev, () => drop.classList.remove("over"));
  drop.addEventListener("drop", e => { e.preventDefault(); dropped = e.dataTransfer.files[0] || null; show(dropped); });
  const progress = el("div", {class: "upload-progress", hidden: true});
  const dupLink = el("p", {class: "dup-link"});
  const f = form("upload grid", [
    drop,
    el("fieldset", {}, el("legend", {}, "About the recording"),
      field("Name", input({name: "name", placeholder: "default: the file name"})),
      field("Road surface", input({name: "road_surface", placeholder: "e.g. cobblestones"})),
      field("Vehicle", input({name: "vehicle", placeholder: "e.g. Honda Monkey 125"})),
      field("Speed", input({name: "speed_m_s", type: "number", step: "any", min: 0}), "m/s (20 km/h = 5.56 m/s); sets the rear delay"),
      field("Tags", input({name: "tags", placeholder: "e.g. proving ground, pass 2"}), "comma separated")),
    el("fieldset", {}, el("legend", {}, "Reading the file"),
      field("Units of channels without one", input({name: "units_all", placeholder: "e.g. g or m/s^2"}),
        "applies to every channel whose header has no unit (converted to SI)"),
      field("Units per channel", input({name: "units_each", placeholder: "AccZ=g, AccX=m/s^2"}), "channel=unit, comma separated"),
      field("Time column", input({name: "time_column", placeholder: "found by name (t, time, time_ms)"})),
      field("Sample rate", input({name: "sample_rate_hz", type: "number", step: "any", min: 0}), "Hz, for files without a time column"),
      el("label", {class: "check"}, input({type: "checkbox", name: "resample", value: "true"}), " resample an irregular time base to a uniform rate"),
      field("Resample rate", input({name: "resample_rate_hz", type: "number", step: "any", min: 0}), "Hz (default: the median rate)")),
    progress,
  ], "Upload", async data => {
    const file = dropped || fileInput.files[0];
    if (!file) throw new Error("choose a file first (or drop one on the box)");
    const body = new FormData();
    body.append("file", file, file.name);
    const units = {};
    const all = (data.get("units_all") || "").trim();
    if (all) units["*"] = all;
    for (const pair of (data.get("units_each") || "").split(",").map(s => s.trim()).filter(Boolean)) {
      const [name, unit] = pair.split("=").map(s => s?.trim());
      if (!name || !unit) throw new Error(`units per channel: "${pair}" is not channel=unit`);
      units[name] = unit;
    }
    if (Object.keys(units).length) body.append("units", JSON.stringify(units));
    for (const k of ["name", "road_surface", "vehicle", "speed_m_s", "tags", "time_column", "sample_rate_hz", "resample_rate_hz"]) {
      const v = (data.get(k) || "").trim();
      if (v) body.append(k, v);
    }
    if (data.get("resample")) body.append("resample", "true");
    progress.hidden = false;
    dupLink.replaceChildren();
    progress.replaceChildren(progressBar(0, "uploading 0 %"));
    try {
      // ?async=true: the server reads the file as a background job; its progress (reading, compressing
      // channel k of n, storing) and ETA are shown here after the transfer, with a cancel button
      let rec = await upload("/recordings?async=true", body, (frac, loaded, total) => progress.replaceChildren(
        progressBar(frac, frac < 1 ? `uploading ${Math.round(100 * frac)} % of ${fileSize(total)}` : "uploaded; the server reads the file…")));
      const job = jobIdOf(rec);
      if (job != null) rec = await followJob(job, jobProgress(progress, job));
      location.hash = "recording/" + rec.id;
    } catch (e) {
      const existing = e.detail?.existing_id;
      if (existing != null) {
        if (e.detail.resample_url) {  // said for the API; in the page: where to click
          e.message = `this file is already stored as recording #${existing}: a uniform copy is made there, with “Resample to a new recording”`;
          dupLink.append(link("recording/" + existing, `open recording #${existing} to resample it →`));
        } else dupLink.append(link("recording/" + existing, `open recording #${existing} →`));
      }
      throw e;
    } finally {
      progress.hidden = true;
    }
  });
  f.append(dupLink);
  f.id = "upload-form";
  return f;
}

export async function showRecordings(view) {
  const list = await api.get("/recordings?limit=200");
  view.replaceChildren(el("h2", {}, "Recordings"),
    section("Upload a recording", uploadForm()),
    section(`Stored recordings (${list.total})`, table(list.items, [
      ["name", r => link("recording/" + r.id, r.name)], ["surface", r => r.road_surface], ["vehicle", r => r.vehicle],
      ["speed [m/s]", r => r.speed_m_s], ["duration [s]", r => r.duration_s], ["format", r => r.format],
      ["size", r => fileSize(r.size_bytes)], ["tags", r => (r.tags || []).join(", ")], ["uploaded", r => when(r.created_at)]],
    {empty: "no recordings yet: upload one above"})));
}

function railsText(q, unit) {
  return (q.rails || []).map(r => `${r.count} samples at the ${r.side === "high" ? "upper" : "lower"} rail ${num(r.value)} ${unit}`).join("; ") +
    " (single samples at the sensor's limit: the peaks above it are lost)";
}

function qualityNotes(rec) {
  const items = [];
  const unitOf = name => rec.channels.find(ch => ch.name === name)?.unit || "";
  for (const c of rec.quality?.channels || []) {
    const parts = [];
    if (c.rails?.length) parts.push(railsText(c, unitOf(c.name)));
    else if (c.clipped_samples) parts.push(`${c.clipped_samples} clipped samples`);
    if (c.flat_samples) parts.push(`${c.flat_samples} samples in flat segments`);
    if (c.time && !c.time.uniform) parts.push(`irregular time base (median step ${num(c.time.dt_median_s * 1e3)} ms, ${c.time.n_gaps} gaps)`);
    if (c.flags?.includes("dc_offset")) parts.push(`mean ${num(c.mean)} vs std ${num(c.std)} (DC offset)`);
    if (!c.unit_known) parts.push("no known unit: give it in the channel table");
    if (parts.length) items.push(el("li", {}, el("strong", {}, c.name), ": ", parts.join("; ")));
  }
  for (const n of rec.quality?.notes || []) items.push(el("li", {}, n));
  for (const s of rec.file_metadata?.skipped_columns || []) items.push(el("li", {}, `column ${s.column} '${s.name}' holds text (e.g. '${s.example}'): skipped`));
  for (const s of rec.file_metadata?.skipped_channels || []) items.push(el("li", {}, `channel '${s.name}' skipped: ${s.reason}`));
  for (const u of rec.file_metadata?.unit_changes || []) items.push(el("li", {}, `unit of '${u.channel}' corrected from ${u.from_unit || "none"} to ${u.to_unit} (values × ${num(u.factor_applied)}) at ${when(u.at)}`));
  for (const u of rec.file_metadata?.units_given || []) items.push(el("li", {}, `unit of '${u.channel}' given at upload: ${u.unit} (→ ${u.si_unit}, × ${num(u.factor)})`));
  return items.length ? el("ul", {class: "notes"}, items) : el("p", {class: "muted"}, "no quality remarks");
}

function unitEditor(rid, c) {
  const box = errorBox();
  const inp = input({value: c.original_unit || "", placeholder: "e.g. g", size: 7, "aria-label": `unit of ${c.name}`, class: "unit-input"});
  const b = el("button", {type: "button", class: "small"}, "set");
  b.addEventListener("click", async () => {
    b.disabled = true; box.clear();
    try {
      await api.patch(`/recordings/${rid}/channels/${encodeURIComponent(c.name)}`, {unit: inp.value});
      window.dispatchEvent(new HashChangeEvent("hashchange"));
    } catch (e) { box.show(e); } finally { b.disabled = false; }
  });
  return el("span", {class: "unit-edit"}, inp, b, box);
}

// A uniform copy of this recording, stored as a new one (POST /recordings/{id}/resample, a job).
function resampleSection(rec) {
  const jobBox = el("div", {class: "job"});
  const irregular = rec.channels.filter(c => !c.uniform).map(c => c.name);
  const f = form("grid resample-form", [
    el("p", {class: "hint"}, irregular.length
      ? `Irregular time base in ${irregular.join(", ")}: a uniform copy (linear interpolation at the median rate, or polyphase to the rate you give) can be exported as RPC III and fitted without interpolation. The original stays as it is.`
      : "Every channel has a uniform time base; give a rate to store a copy at another rate (polyphase, anti-aliased). The original stays as it is."),
    field("Rate", input({name: "rate_hz", type: "number", step: "any", min: 0, placeholder: irregular.length ? "median rate" : "e.g. 256"}), "Hz"),
    field("Name of the copy", input({name: "name", placeholder: `${rec.name} (resampled …)`})),
    jobBox,
  ], "Resample to a new recording", async data => {
    const body = {};
    const rate = (data.get("rate_hz") || "").trim(); if (rate) body.rate_hz = Number(rate);
    const name = (data.get("name") || "").trim(); if (name) body.name = name;
    let copy = await request(`/recordings/${rec.id}/resample?async=true`, {method: "POST", json: body});
    const job = jobIdOf(copy);
    if (job != null) copy = await followJob(job, jobProgress(jobBox, job));
    location.hash = "recording/" + copy.id;
  });
  f.id = "resample-form";
  const from = rec.file_metadata?.resampled_from;
  // folded unless there is something to resample (an irregular time base)
  return section("Resample", from ? el("p", {}, "This is a resampled copy of ", link("recording/" + from.recording_id, `recording #${from.recording_id}`),
    from.rate_hz ? ` at ${num(from.rate_hz)} Hz.` : " at its median rate.") : null,
  el("details", {class: "resample", open: irregular.length ? true : null},
    el("summary", {}, irregular.length ? "a uniform copy of the irregular channels" : "a copy at another sample rate"), f));
}

export async function showRecording(view, id) {
  const rec = await api.get(`/recordings/${id}`);
  const flags = rec.quality?.flags || [];
  const anyIrregular = rec.channels.some(c => !c.uniform);
  const rpcBox = errorBox();
  const rpc = el("a", {href: `api/recordings/${id}/export?format=rpc3`, class: "button", id: "export-rpc3"}, "Export RPC III");
  rpc.addEventListener("click", async ev => {
    // RPC III needs one uniform time base: ask first, so a refusal is shown here, not as a raw JSON page.
    ev.preventDefault();
    rpcBox.clear();
    const r = await fetch(rpc.href, {method: "GET"});
    if (!r.ok) {
      const body = await r.json().catch(() => ({}));
      rpcBox.show(new Error((typeof body.detail === "string" ? body.detail : JSON.stringify(body.detail)) +
        (anyIrregular ? " — export CSV instead (it keeps the timestamps), or make a uniform copy with “Resample” below and export that." : "")));
      return;
    }
    const blob = await r.blob();
    const a = el("a", {href: URL.createObjectURL(blob), download: (rec.original_filename.replace(/\.[^.]*$/, "") || "recording") + ".rsp"});
    document.body.append(a); a.click(); a.remove();
  });
  const plots = el("div", {class: "plots"});
  view.replaceChildren(
    el("h2", {}, rec.name),
    el("p", {class: "muted"}, `${rec.format.toUpperCase()} · ${rec.original_filename} · ${fileSize(rec.size_bytes)} · ${num(rec.duration_s, 5)} s · uploaded ${when(rec.created_at)} · sha256 ${rec.sha256.slice(0, 12)}…`),
    el("p", {}, rec.road_surface ? `Surface: ${rec.road_surface}. ` : "", rec.vehicle ? `Vehicle: ${rec.vehicle}. ` : "",
      rec.speed_m_s != null ? `Speed: ${num(rec.speed_m_s)} m/s (${num(rec.speed_m_s * 3.6, 3)} km/h).` : "Speed not given (needed for the rear delay)."),
    el("div", {class: "flags"}, flags.length ? flags.map(f => (flags.includes("resampled") && ORIGINAL_TIME_FLAGS.includes(f)
      ? el("span", {class: "badge muted", title: f}, `${flagWords(f)} (before resampling)`) : flagBadge(f)))
      : el("span", {class: "badge ok"}, "no quality flags")),
    section("Channels", table(rec.channels, [
      ["channel", c => c.name], ["unit (SI)", c => c.unit || "–"], ["recorded in", c => unitEditor(id, c)],
      ["rate [Hz]", c => c.sample_rate_hz], ["samples", c => c.n_samples],
      ["time base", c => (c.uniform ? "uniform" : "irregular (own timestamps)")],
      ["min", c => withUnit(c.stats.min, c.unit)], ["max", c => withUnit(c.stats.max, c.unit)], ["std", c => withUnit(c.stats.std, c.unit)],
      ["export", c => el("a", {href: `api/recordings/${id}/export?format=csv&channels=${encodeURIComponent(c.name)}`}, "CSV")]]),
    el("p", {class: "hint"}, "“recorded in”: the unit the logger wrote; setting it converts the values to SI and marks older fits of the channel as stale.")),
    el("div", {class: "actions"}, link("fits/" + id, "Fit a window →"), " ",
      el("a", {href: `api/recordings/${id}/export?format=csv`, class: "button"}, "Export all channels (CSV)"), " ", rpc, rpcBox,
      actionButton("Delete recording", async () => {
        if (!window.confirm(`Delete recording “${rec.name}” and its samples?`)) return;
        await api.del(`/recordings/${id}`);
        location.hash = "recordings";
      }, {busyLabel: "deleting…"})),
    section("Quality", qualityNotes(rec)),
    resampleSection(rec),
    section("Channels over time", plots));
  for (const c of rec.channels) {
    const s = await api.get(`/recordings/${id}/channels/${encodeURIComponent(c.name)}/samples?max_points=2000`);
    plots.append(envelopePlot(s, {title: `${c.name}${rec.sensor_locations?.[c.name] ? " (" + rec.sensor_locations[c.name] + ")" : ""}`,
      yLabel: axisLabel(s.unit), height: 190}));
  }
  void select;
}
