// The sign-in page: POST api/auth/login sets the session cookie (HttpOnly) and the CSRF cookie,
// then back to the page the user came from (?next=#hash, only a hash: never another site).
"use strict";

import {describeDetail} from "./api.js";

const form = document.getElementById("login-form");
const error = document.getElementById("login-error");

function nextPage() {
  const next = new URLSearchParams(location.search).get("next") || "";
  return "./" + (next.startsWith("#") ? next : "");
}

form.addEventListener("submit", async e => {
  e.preventDefault();
  error.hidden = true;
  const data = Object.fromEntries(new FormData(form));
  const button = form.querySelector("button");
  button.disabled = true;
  try {
    const r = await fetch("api/auth/login", {
      method: "POST",
      headers: {"content-type": "application/json"},
      body: JSON.stringify({username: data.username, password: data.password}),
      credentials: "same-origin",
    });
    if (r.ok) { location.assign(nextPage()); return; }
    const body = await r.json().catch(() => null);
    error.textContent = describeDetail(r.status, body && body.detail);
    error.hidden = false;
  } catch {
    error.textContent = "the server cannot be reached (is RoadLab running?)";
    error.hidden = false;
  } finally {
    button.disabled = false;
  }
});
