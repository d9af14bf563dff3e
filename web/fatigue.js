// Fatigue damage sections, added below the recording, reference and run pages, and each campaign
// card's damage on the campaigns page (the planner is in the campaign builder, js/pages/campaigns.js). The pages need not know about it: it watches #view and appends its section
// after a page has rendered (and again after a refresh). HTTP goes through js/api.js like every page
// (session headers, errors in words), errors are shown with ui.js's error box beside their cause.
"use strict";

import {request} from "./js/api.js";
import {busy, errorBox} from "./js/ui.js";

(function () {
  const view = document.getElementById("view");
  if (!view) return;
  const cache = new Map();  // hash -> built section (re-appended after a page refresh, not re-fetched)

  const get = (path, options) => request(path, options);

  function el(tag, attrs, ...children) {
    const e = document.createElement(tag);
    for (const [k, v] of Object.entries(attrs || {})) {
      if (k.startsWith("on")) e.addEventListener(k.slice(2), v); else e.setAttribute(k, v);
    }
    for (const c of children.flat(Infinity)) e.append(c instanceof Node ? c : document.createTextNode(c ?? ""));
    return e;
  }

  const num = v => (typeof v === "number" ? (Math.abs(v) >= 1e4 || (Math.abs(v) < 1e-3 && v !== 0) ? v.toExponential(3) : v.toPrecision(4)) : v ?? "");
  const pct = v => (typeof v === "number" ? (100 * v >= 0.01 ? (100 * v).toPrecision(3) : (100 * v).toExponential(1)) + " %" : "");

  function table(rows, columns) {
    return el("table", {class: "fatigue"},
      el("tr", {}, columns.map(c => el("th", {}, c[0]))),
      rows.map(r => el("tr", {}, columns.map(c => {
        const v = c[1](r);
        return el("td", {class: typeof v === "number" ? "num" : ""}, v instanceof Node ? v : num(v));
      }))));
  }

  // Range-mean matrix as a heat map: rows = range bins (bottom = small), columns = mean bins; log colour.
  function matrixPlot(m, unit, title) {
    const rows = m.counts.length, cols = m.counts[0].length, cell = 16, left = 70, bottom = 40, top = 20;
    const c = el("canvas", {width: left + cols * cell + 20, height: top + rows * cell + bottom, title});
    const g = c.getContext("2d");
    const max = Math.max(...m.counts.flat(), 0);
    g.font = "11px sans-serif";
    for (let i = 0; i < rows; i++) for (let j = 0; j < cols; j++) {
      const n = m.counts[i][j];
      const s = n > 0 ? Math.log10(1 + n) / Math.log10(1 + max) : 0;
      g.fillStyle = n > 0 ? `hsl(${240 - 240 * s}, 80%, ${70 - 30 * s}%)` : "#f4f4f4";
      g.fillRect(left + j * cell, top + (rows - 1 - i) * cell, cell - 1, cell - 1);
    }
    g.fillStyle = "#333";
    g.fillText(`range [${unit}] 0 … ${num(m.row_edges[rows])}`, 2, top - 6);
    g.fillText(`mean [${unit}] ${num(m.col_edges[0])} … ${num(m.col_edges[cols])}`, left, top + rows * cell + 16);
    g.fillText(`cycles per bin, log colour (max ${num(max)})`, left, top + rows * cell + 32);
    return c;
  }

  function slopes(pd) { return Object.keys(pd || {}).sort((a, b) => +a - +b); }

  function damageTable(items, unitOf) {
    const ks = slopes(items[0]?.d?.pseudo_damage);
    return table(items, [
      ["channel", r => r.name], ["unit", r => unitOf(r)], ["cycles", r => r.d.cycles],
      ["largest range", r => r.d.max_range],
      ...ks.map(k => [`Σ n S^${k} [(unit)^${k}]`, r => r.d.pseudo_damage[k]]),
      ...ks.map(k => [`S_eq k=${k} at ${num(items[0].d.n_eq)} cycles`, r => r.d.damage_equivalent_range[k]])]);
  }

  function settingsLine(s, stored) {
    const where = stored === true ? "; stored with the record" : stored === false ? "; counted for this view" : "";
    return el("p", {class: "muted"}, `rainflow ${s.method}, residue ${s.residue}, ${s.class_count} classes of ${num(s.class_width)}, ` +
      `hysteresis ${num(s.hysteresis)}; S = cycle range in SI, C = 1 (${s.counting_library})${where}`);
  }

  const matrices = items => el("div", {class: "fatigue-matrices"}, items.map(c => el("figure", {},
    matrixPlot(c.d.range_mean_matrix, c.unit, c.name), el("figcaption", {}, `${c.name}: range-mean matrix`))));

  async function recordingSection(id) {
    const d = await get(`/recordings/${id}/damage`);
    const ok = d.channels.filter(c => !c.skipped).map(c => ({name: c.name, unit: c.unit, d: c}));
    return [damageTable(ok, r => r.unit), ok.length ? settingsLine(ok[0].d.settings, d.stored) : "", matrices(ok)];
  }

  async function referenceSection(id) {
    const d = await get(`/references/${id}/damage`);
    const rows = [];
    for (const [act, q] of Object.entries(d.actuators)) {
      rows.push({name: `${act} x`, unit: "m", d: q.displacement_m});
      rows.push({name: `${act} a`, unit: "m/s²", d: q.acceleration_m_s2});
    }
    const kept = d.kept_of_source;
    const keptRows = slopes(kept.damage_kept).map(k => ({k, v: kept.damage_kept[k]}));
    return [damageTable(rows, r => r.unit), settingsLine(rows[0].d.settings, d.stored),
      el("h4", {}, "Damage kept of the road"),
      el("p", {}, kept.damage_kept_per_actuator
        ? `counted against the road at the requested scale ${num(kept.requested_scale)} (${kept.mode === "keep_damage" ? "keep damage" : "scaled"}${kept.edited ? ", edited" : ""}): the worse actuator per k; per actuator under Durability above`
        : `scale ${num(kept.scale)} of the requested ${num(kept.requested_scale)}: every range × ${num(kept.scale / kept.requested_scale)}`),
      table(keptRows, [["k", r => r.k], ["damage kept", r => pct(r.v)]]),
      el("div", {class: "fatigue-matrices"}, Object.entries(d.actuators).map(([act, q]) => el("figure", {},
        matrixPlot(q.displacement_m.range_mean_matrix, "m", act), el("figcaption", {}, `${act} displacement: range-mean matrix`))))];
  }

  async function runSection(id) {
    const d = await get(`/runs/${id}/damage`);  // 404 until the run has a result: retried on the next refresh
    const rows = [];
    for (const [act, q] of Object.entries(d.actuators)) {
      rows.push({name: `${act} measured x`, unit: "m", d: q.measured_x_m});
      rows.push({name: `${act} commanded x`, unit: "m", d: q.commanded_x_m});
    }
    if (!rows.length) return [el("p", {class: "muted"}, d.note)];
    const ratio = Object.entries(d.actuators).map(([act, q]) => ({act, ...q.measured_over_commanded}));
    const ks = slopes(d.actuators.front.measured_over_commanded);
    const response = Object.entries(d.response || {}).map(([name, q]) => ({name, unit: q.unit, d: q}));
    return [damageTable(rows, r => r.unit), settingsLine(rows[0].d.settings, d.stored),
      el("h4", {}, "Damage done / damage asked"),
      table(ratio, [["actuator", r => r.act], ...ks.map(k => [`k = ${k}`, r => pct(r[k])])]),
      matrices(rows.filter(r => r.name.includes("measured"))),
      el("h4", {}, "Response channels (the bike on the rig)"),
      response.length ? [damageTable(response, r => r.unit), matrices(response)] : el("p", {class: "muted"}, "this run recorded no response channels"),
      el("p", {class: "muted"}, d.note)];
  }

  // One campaign card's damage: per block and channel, accumulated (measured on the rig) against the target.
  async function campaignDamage(id) {
    const rep = await get(`/campaigns/${id}/report`);
    const d = rep.damage, k = d.plan_k;
    const rows = [];
    for (const b of d.blocks) for (const [name, c] of Object.entries(b.channels)) rows.push({b, name, c});
    const figs = [];
    for (const b of d.blocks) {
      const ref = await get(`/references/${b.reference_id}/damage`);
      figs.push(el("figure", {}, matrixPlot(ref.actuators.front.displacement_m.range_mean_matrix, "m", "asked"),
        el("figcaption", {}, `block ${b.position + 1}: reference #${b.reference_id} front, asked (one repetition)`)));
      for (const act of ["front", "rear"]) {
        const acc = b.channels[act]?.accumulated_range_mean_matrix;
        if (acc) figs.push(el("figure", {}, matrixPlot(acc, "m", "done"),
          el("figcaption", {}, `block ${b.position + 1}: ${act}, measured, ${b.completed_runs_counted} runs accumulated`)));
      }
    }
    // the campaign's accumulated matrices (actuators; the response channels' are in the JSON report)
    if (d.blocks.length > 1) for (const act of ["front", "rear"]) {
      const t = d.channels[act];
      if (t?.accumulated_range_mean_matrix) figs.push(el("figure", {class: "campaign-matrix"}, matrixPlot(t.accumulated_range_mean_matrix, t.unit, act),
        el("figcaption", {}, `campaign: ${act}, all completed runs accumulated`)));
    }
    const flag = d.behind_plan ? el("span", {class: "badge warn"}, "behind plan")
      : d.over_testing ? el("span", {class: "badge warn"}, "over-testing") : el("span", {class: "badge ok"}, "on plan");
    return el("div", {class: "campaign-damage"},
      el("h4", {}, "Fatigue damage ", flag),
      el("p", {class: "muted"}, `target: ${d.target_meaning}; behind plan below ${pct(d.behind_threshold)}, over-testing above ${pct(d.over_threshold)} of the plan at k = ${k}`),
      table(rows, [["block", r => String(r.b.position + 1)], ["channel", r => r.name], ["unit", r => r.c.unit],
        ["runs", r => String(r.c.runs ?? r.b.completed_runs_counted)],
        ...d.k.map(kk => [`done Σ n S^${kk}`, r => r.c.accumulated[kk]]),
        [`target k=${k}`, r => r.c.target?.[k] ?? "–"],
        [`done / plan k=${k}`, r => (r.c.ratio_to_plan ? pct(r.c.ratio_to_plan[k]) : "–")],
        [`of target k=${k}`, r => (r.c.fraction_of_target ? pct(r.c.fraction_of_target[k]) : "–")],
        ["", r => (r.c.behind_plan ? el("span", {class: "badge warn"}, "behind") : r.c.over_testing ? el("span", {class: "badge warn"}, "over-testing") : "")]]),
      d.blocks.filter(b => b.problem).map(b => el("p", {class: "warning"}, `block ${b.position + 1}: ${b.problem}`)),
      el("div", {class: "fatigue-matrices"}, figs),
      targetForm(id, d.target));
  }

  function targetForm(id, target) {
    const form = el("form", {class: "inline"},
      el("label", {}, "Target: equivalent to [km] ", el("input", {name: "distance_km", type: "number", step: "any", min: "0", value: target?.distance_km ?? "", required: ""})),
      el("label", {}, "k ", el("input", {name: "k", type: "number", step: "any", value: target?.k ?? 5})),
      el("label", {}, "behind below ", el("input", {name: "behind_threshold", type: "number", step: "any", min: "0", max: "1", value: target?.behind_threshold ?? 0.9})),
      el("label", {}, "over-testing above ", el("input", {name: "over_threshold", type: "number", step: "any", min: "1", value: target?.over_threshold ?? 1.5})),
      el("button", {type: "submit", class: "small"}, "Set damage target"));
    const box = errorBox();
    form.addEventListener("submit", ev => {
      ev.preventDefault();
      busy(form.querySelector("button"), box, async () => {
        const f = Object.fromEntries(new FormData(form));
        await get(`/campaigns/${id}/damage-target`, {method: "PUT", json: {distance_km: +f.distance_km, k: +f.k, behind_threshold: +f.behind_threshold, over_threshold: +f.over_threshold}});
        for (const key of [...cards.keys()]) if (key.startsWith(`${id}/`)) cards.delete(key);
        window.dispatchEvent(new HashChangeEvent("hashchange"));
      }, "setting…");
    });
    return [form, box];
  }

  const cards = new Map();  // campaign id -> built damage block (re-attached after a refresh)
  async function attachCampaignCards() {
    for (const card of view.querySelectorAll(".campaign[data-campaign-id]")) {
      const id = `${card.dataset.campaignId}/${card.dataset.runsCompleted}`;  // counted again when a run completes
      if (card.querySelector(".campaign-damage")) continue;
      if (!cards.has(id)) {
        cards.set(id, null);
        try { cards.set(id, await campaignDamage(card.dataset.campaignId)); } catch (e) {
          const box = errorBox(); box.show(new Error("fatigue damage: " + (e.message || e)));
          cards.set(id, el("div", {class: "campaign-damage"}, box));
        }
      }
      const block = cards.get(id);
      if (block && card.isConnected && !card.querySelector(".campaign-damage")) card.append(block);
    }
  }

  async function build(hash) {
    const [page, arg] = hash.slice(1).split("/");
    let parts;
    if (page === "recording" && arg) parts = await recordingSection(arg);
    else if (page === "reference" && arg) parts = await referenceSection(arg);
    else if (page === "run" && arg) parts = await runSection(arg);
    else return null;
    return el("section", {id: "fatigue-section"}, el("h3", {}, "Fatigue damage"), parts);
  }

  let pending = null;
  async function attach() {
    const hash = location.hash || "#recordings";
    if (hash === "#campaigns" && view.getAttribute("aria-busy") !== "true") attachCampaignCards();
    if (view.getAttribute("aria-busy") === "true" || document.getElementById("fatigue-section")) return;
    if (!view.childElementCount || pending === hash) return;
    if (!cache.has(hash)) {
      pending = hash;
      try { cache.set(hash, await build(hash)); } catch (e) {  // not cached: tried again after the next render
        if (location.hash === hash && !document.getElementById("fatigue-section")) {
          // not there yet (e.g. a run still running: 404/409) in grey; anything else as an error
          let shown;
          if (e.status === 404 || e.status === 409) shown = el("p", {class: "muted"}, "fatigue damage: " + e.message);
          else { shown = errorBox(); shown.show(new Error("fatigue damage could not be computed: " + (e.message || e))); }
          view.append(el("section", {id: "fatigue-section"}, shown));
        }
        return;
      } finally { pending = null; }
    }
    const section = cache.get(hash);
    if (section && location.hash === hash && !document.getElementById("fatigue-section")) view.append(section);
  }

  new MutationObserver(() => { attach(); }).observe(view, {childList: true, attributes: true, attributeFilter: ["aria-busy"]});
  window.addEventListener("hashchange", () => setTimeout(attach, 0));
  setTimeout(attach, 0);
})();
