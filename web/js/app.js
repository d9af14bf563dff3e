// RoadLab browser UI: hash router over the pages in js/pages/. Talks only to this server's API
// (js/api.js); every number carries its SI unit; errors are shown in words beside their cause.
"use strict";

import {api, toSignIn} from "./api.js";
import {health} from "./app-state.js";
import {el} from "./ui.js";
import {showRecording, showRecordings} from "./pages/recordings.js";
import {showFit, showFits} from "./pages/fits.js";
import {showReference, showReferenceBuilder, showReferences} from "./pages/references.js";
import {showRigs, showRun, showRunBuilder, showRuns} from "./pages/runs.js";
import {showCampaigns} from "./pages/campaigns.js";
import {showIteration, showIterations} from "./pages/iterations.js";
import {showAudit} from "./pages/audit.js";

const view = document.getElementById("view");
const pageError = document.getElementById("error");

// page name -> [render(view, arg), nav section, auto-refresh seconds or 0]
const PAGES = {
  recordings: [showRecordings, "recordings", 0], recording: [showRecording, "recordings", 0],
  fits: [showFits, "recordings", 0], fit: [showFit, "recordings", 0],
  references: [showReferences, "references", 0], reference: [showReference, "references", 0],
  "reference-new": [showReferenceBuilder, "references", 0],
  rigs: [showRigs, "rigs", 5], runs: [showRuns, "runs", 3], run: [showRun, "runs", 1], "run-new": [showRunBuilder, "runs", 0],
  campaigns: [showCampaigns, "campaigns", 4],
  iterations: [showIterations, "iterations", 0], iteration: [showIteration, "iterations", 2],
  audit: [showAudit, "audit", 0],
};

let timer = null;
let generation = 0;

function showPageError(e) {
  pageError.textContent = `This page could not be shown: ${e.message || e}`;
  pageError.hidden = false;
}

// Render the page for the current hash off-screen, then swap it in (a newer navigation wins).
// Auto-refresh redraws lists and live runs, but never a page whose form is being edited.
async function route({refresh = false} = {}) {
  const mine = ++generation;
  const [name, arg] = (location.hash.slice(1) || "recordings").split("/");
  const [render, nav, every] = PAGES[name] || PAGES.recordings;
  for (const a of document.querySelectorAll("header nav a")) a.classList.toggle("current", a.dataset.nav === nav);
  clearTimeout(timer);
  if (!refresh) { view.setAttribute("aria-busy", "true"); delete view.dataset.edited; }
  let again = every;
  try {
    const target = document.createElement("div");
    await render(target, decodeURIComponent(arg || ""));
    if (mine !== generation) return;
    if (!(refresh && view.dataset.edited)) view.replaceChildren(...target.childNodes);
    if (target.dataset.final) again = 0;  // e.g. a finished run: nothing changes any more
    pageError.hidden = true;
  } catch (e) {
    if (mine !== generation) return;
    showPageError(e);
  } finally {
    if (mine === generation) {
      view.removeAttribute("aria-busy");
      document.body.dataset.page = name;
    }
  }
  if (again && mine === generation) timer = setTimeout(() => route({refresh: true}), again * 1000);
}

window.addEventListener("hashchange", () => route());
view.addEventListener("input", () => { view.dataset.edited = "1"; });
window.addEventListener("unhandledrejection", e => showPageError(e.reason));
api.get("/auth/me").then(me => {
  document.getElementById("whoami").textContent = `${me.user} (${me.role})`;
  if (me.role === "admin") document.getElementById("nav-audit").hidden = false;  // the API allows admins only
  const out = document.getElementById("sign-out");
  out.hidden = false;
  out.addEventListener("click", () => api.post("/auth/logout").finally(() => toSignIn()));
}).catch(e => { if (e.status === 401) toSignIn(); });
api.get("/health").then(h => {
  Object.assign(health, h);
  document.getElementById("health").textContent = `server ${h.status} · v${h.version} · ${h.database}`;
}).catch(() => { document.getElementById("health").textContent = "server unreachable"; }).finally(() => route());
void el;
