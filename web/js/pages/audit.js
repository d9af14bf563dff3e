// The audit log (admins): who did what to which record, from where; newest first, filter by action.
"use strict";

import {api} from "../api.js";
import {el, section, table, when} from "../ui.js";

const TARGET_PAGES = {recording: "recording", run: "run", reference: "reference", fit: "fit", campaign: "campaigns", rig: "rigs"};

function target(e) {
  if (!e.target_type) return "–";
  const text = `${e.target_type} ${e.target_id ?? ""}`.trim();
  const page = TARGET_PAGES[e.target_type];
  if (!page || e.target_id == null || e.action.endsWith(".delete")) return text;
  const hash = ["campaigns", "rigs"].includes(page) ? page : `${page}/${e.target_id}`;
  return el("a", {href: "#" + hash}, text);
}

export async function showAudit(view, arg) {
  const action = arg || "";
  const page = await api.get(`/audit?limit=200${action ? "&action=" + encodeURIComponent(action) : ""}`);
  const filter = el("form", {id: "audit-filter", class: "inline"},
    el("label", {}, "action ", el("input", {name: "action", value: action, placeholder: "run, run.abort, rig…"})),
    el("button", {type: "submit"}, "Filter"));
  filter.addEventListener("submit", e => {
    e.preventDefault();
    location.hash = "audit/" + encodeURIComponent(new FormData(filter).get("action").trim());
  });
  view.append(section(`Audit log (${page.total} events, newest first)`, filter,
    table(page.items, [
      ["when", e => when(e.at)], ["who", e => e.actor], ["role", e => e.role || "–"], ["from", e => e.client],
      ["did", e => e.action], ["to", target], ["detail", e => JSON.stringify(e.detail)],
    ], {empty: "no events", cls: "audit"})));
}
