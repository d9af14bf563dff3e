// Campaigns: builder (ordered blocks of reference x repetitions or duration, rig, schedule, and the
// damage planner: "equivalent to D km of this road" -> repetitions per block), list with progress,
// ETA and pause/resume/cancel (errors shown beside the button).
"use strict";

import {api} from "../api.js";
import {actionButton, busy, duration, el, errorBox, field, form, input, link, num, numberOrNull, progressBar, section, select, stateBadge, table, when} from "../ui.js";

const PRESETS = [["backstepping", "backstepping (default)"], ["pid", "PID + FF"], ["pid-dp", "PID + FF + delta-P"], ["adaptive", "adaptive"]];

// The damage target of the builder: {distance_km, k, road_km?} or null when no distance is given.
function targetOf(f) {
  const d = numberOrNull(f.querySelector("[name=target_km]").value);
  if (d == null) return null;
  const t = {distance_km: d, k: numberOrNull(f.querySelector("[name=target_k]").value) ?? 5};
  const road = numberOrNull(f.querySelector("[name=road_km]").value);
  if (road != null) t.road_km = road;
  return t;
}

// Plan one block to the target (POST /campaigns/plan): fill its repetitions, show governing actuator,
// rig time and the amplitude factor / time trade-off.
function planBlock(row, out) {
  const button = el("button", {type: "button", class: "small plan-button"}, "plan to target");
  const box = errorBox();
  button.addEventListener("click", () => busy(button, box, async () => {
    const t = targetOf(row.closest("form"));
    if (!t) throw new Error("give the damage target (equivalent to … km) above the blocks first");
    out.replaceChildren();
    const p = await api.post("/campaigns/plan", {reference_id: +row.querySelector("[name=ref]").value, ...t});
    row.querySelector("[name=reps]").value = p.repetitions;
    row.querySelector("[name=hours]").value = "";
    out.replaceChildren(el("p", {}, `${p.repetitions} repetitions of ${num(p.block_duration_s, 4)} s = ${duration(p.rig_time_s)} on the rig ` +
        `for ${num(p.target_distance_km)} km (${num(p.road_distance_km, 3)} km of road per repetition); governing actuator ${p.governing_channel}; ` +
        `over-test ${Object.entries(p.over_test).map(([a, v]) => `${a} ${num(v, 3)}×`).join(", ")} (k = ${num(p.k)})`),
      table(p.amplitude_tradeoff, [["amplitude factor λ", r => r.amplitude_factor], ["repetitions", r => r.repetitions],
        ["rig time", r => duration(r.rig_time_s)], [`time × λ^-${num(p.k)}`, r => r.time_factor]], {cls: "tradeoff"}));
  }, "planning…"));
  return [button, box];
}

function blockRow(refs, index) {
  const planOut = el("div", {class: "block-plan"});
  const row = el("div", {class: "block-row"},
    el("span", {class: "block-no"}, `block ${index + 1}`),
    field("Reference", select({name: "ref"}, refs.map(r => [r.id, `#${r.id} ${r.name} (${num(r.duration_s, 4)} s)`]))),
    field("Repeat", input({name: "reps", type: "number", min: 1, value: 10}), "times"),
    field("or run for", input({name: "hours", type: "number", step: "any", min: 0, placeholder: "e.g. 8"}), "h (instead of repetitions)"),
    field("Controller", select({name: "ctrl"}, PRESETS)));
  const remove = el("button", {type: "button", class: "small"}, "remove");
  remove.addEventListener("click", () => row.remove());
  row.append(...planBlock(row, planOut), remove, planOut);
  return row;
}

function builder(refs, rigs) {
  const blocks = el("div", {class: "blocks"}, blockRow(refs, 0));
  const add = el("button", {type: "button", class: "small"}, "+ add block");
  add.addEventListener("click", () => blocks.append(blockRow(refs, blocks.children.length)));
  const f = form("campaign-form", [
    el("div", {class: "grid"},
      field("Name", input({name: "name", placeholder: "Cobblestones 200x, then paving stones 500x"})),
      field("Rig", select({name: "rig_id"}, rigs.map(r => [r.id, `#${r.id} ${r.name}`]))),
      field("Start", input({name: "start_at", type: "datetime-local"}), "local time; empty: as soon as the rig is free"),
      field("Priority", input({name: "priority", type: "number", value: 0}))),
    el("fieldset", {class: "damage-target"}, el("legend", {}, "Damage target (optional)"),
      field("Equivalent to", input({name: "target_km", type: "number", step: "any", min: 0, placeholder: "e.g. 1000"}), "km of each block's road; “plan to target” fills the repetitions"),
      field("Fatigue slope k", input({name: "target_k", type: "number", step: "any", min: 1, value: 5}), "pseudo-damage Σ n S^k of the actuator displacement"),
      field("Road per repetition", input({name: "road_km", type: "number", step: "any", min: 0, placeholder: "speed × duration"}), "km (default: the recording's speed × the reference's road time)")),
    el("h4", {}, "Blocks, in order"), blocks, add],
  "Create campaign", async (data, f) => {
    const body = {name: (data.get("name") || "").trim(), rig_id: +data.get("rig_id"), priority: +data.get("priority") || 0, blocks: []};
    if (!body.name) throw new Error("give the campaign a name");
    if (!data.get("rig_id")) throw new Error("no rig registered yet");
    const start = data.get("start_at");
    if (start) body.start_at = new Date(start).toISOString();
    for (const row of f.querySelectorAll(".block-row")) {
      const get = n => row.querySelector(`[name=${n}]`).value;
      const b = {reference_id: +get("ref"), controller: {kind: get("ctrl")}};
      if (get("hours").trim()) b.duration_s = +get("hours") * 3600; else b.repetitions = +get("reps");
      body.blocks.push(b);
    }
    if (!body.blocks.length) throw new Error("add at least one block");
    const created = await api.post("/campaigns", body);
    const target = targetOf(f);  // the report then measures the runs' damage against it
    if (target) await api.put(`/campaigns/${created.id}/damage-target`, target);
    window.dispatchEvent(new HashChangeEvent("hashchange"));
  });
  f.id = "campaign-form";
  return f;
}

export async function showCampaigns(view) {
  const [list, refs, rigs] = await Promise.all([api.get("/campaigns?limit=200"), api.get("/references?limit=200"), api.get("/rigs?limit=200")]);
  const act = (c, what, label) => actionButton(label, async () => {
    await api.post(`/campaigns/${c.id}/${what}`, what === "pause" ? {reason: "paused from the web UI"} : undefined);
    window.dispatchEvent(new HashChangeEvent("hashchange"));
  }, {cls: "small", busyLabel: "…"});
  const cards = list.items.map(c => el("div", {class: "campaign", "data-campaign-id": c.id, "data-runs-completed": c.progress.runs_completed},
    el("h4", {}, `#${c.id} ${c.name} `, stateBadge(c.state)),
    progressBar(c.progress.fraction, `${c.progress.runs_completed} of ${c.progress.runs_total} runs · ${Math.round(100 * c.progress.fraction)} %`),
    el("p", {class: "muted"}, `rig ${rigs.items.find(r => r.id === c.rig_id)?.name ?? ""} #${c.rig_id} · ${c.progress.runs_unsuccessful} unsuccessful · remaining ${duration(c.progress.eta_s)}`,
      c.progress.expected_finish_at ? ` · expected finish ${when(c.progress.expected_finish_at)}` : "", c.start_at ? ` · starts ${when(c.start_at)}` : "",
      c.progress.current_run_id ? [" · now ", link("run/" + c.progress.current_run_id, "run #" + c.progress.current_run_id)] : ""),
    c.pause_reason ? el("p", {class: "warning"}, `paused: ${c.pause_reason}`) : "",
    table(c.blocks, [["block", b => b.position + 1], ["reference", b => link("reference/" + b.reference_id, "#" + b.reference_id)],
      ["repetitions", b => b.repetitions], ["each [s]", b => b.reference_duration_s], ["controller", b => b.controller.kind],
      ["completed", b => b.completed], ["unsuccessful", b => b.unsuccessful], ["progress", b => progressBar(b.fraction)]]),
    el("div", {class: "actions"}, act(c, "pause", "Pause"), act(c, "resume", "Resume"), act(c, "cancel", "Cancel"),
      el("a", {href: `api/campaigns/${c.id}/report`, target: "_blank"}, "campaign report (JSON)"))));
  view.replaceChildren(el("h2", {}, "Campaigns"),
    refs.items.length ? section("Plan a campaign", builder(refs.items, rigs.items)) : el("p", {}, "Build a reference first."),
    section(`Campaigns (${list.total})`, cards.length ? cards : el("p", {class: "muted"}, "no campaigns yet")));
}
