// The one place that talks HTTP to the RoadLab API. Every request goes through request():
// the browser sends the HttpOnly session cookie itself; the CSRF header is added here and only here,
// and a 401 (not signed in, or the sign-in expired) goes to the sign-in page.
"use strict";

export class ApiError extends Error {
  constructor(status, detail, path) {
    super(describeDetail(status, detail));
    this.status = status;
    this.detail = detail;
    this.path = path;
  }
}

// FastAPI's {"detail": ...} in words: a string, a list of validation errors, or an object with a message.
export function describeDetail(status, detail) {
  if (detail == null || detail === "") return `the server answered ${status}`;
  if (typeof detail === "string") return detail;
  if (Array.isArray(detail)) {
    return detail.map(d => {
      const loc = (d.loc || []).filter(p => p !== "body").join(".");
      return (loc ? loc + ": " : "") + (d.msg || JSON.stringify(d));
    }).join("; ");
  }
  if (typeof detail === "object") {
    let text = detail.message || detail.reason || JSON.stringify(detail);
    if (detail.existing_id != null && !text.includes(`#${detail.existing_id}`)) text += ` (it is recording #${detail.existing_id})`;
    return text;
  }
  return String(detail);
}

export function cookie(name) {
  const m = document.cookie.match(new RegExp("(?:^|; )" + name + "=([^;]*)"));
  return m ? decodeURIComponent(m[1]) : null;
}

// Extra headers of every request: the signed-in session's CSRF token (the server refuses a change
// without it; a page on another site cannot read the cookie it comes from).
export const session = {headers: () => { const t = cookie("roadlab_csrf"); return t ? {"X-CSRF-Token": t} : {}; }};

// Not signed in (401): to the sign-in page, which comes back to this page afterwards.
export function toSignIn() {
  location.assign("login.html?next=" + encodeURIComponent(location.hash || ""));
}

async function parse(r) {
  if (r.status === 204) return null;
  const type = r.headers.get("content-type") || "";
  return type.includes("json") ? r.json() : r.text();
}

export async function request(path, {method = "GET", json, form, signal} = {}) {
  const headers = {...session.headers()};
  let body;
  if (json !== undefined) { headers["content-type"] = "application/json"; body = JSON.stringify(json); }
  else if (form !== undefined) body = form;
  let r;
  try {
    r = await fetch("api" + path, {method, headers, body, signal, credentials: "same-origin"});
  } catch (e) {
    if (e.name === "AbortError") throw e;
    throw new ApiError(0, "the server cannot be reached (is RoadLab running?)", path);
  }
  const data = await parse(r).catch(() => null);
  if (r.status === 401 && !path.startsWith("/auth/")) toSignIn();
  if (!r.ok) throw new ApiError(r.status, data && typeof data === "object" ? data.detail : data, path);
  return data;
}

export const api = {
  get: (path, opts) => request(path, opts),
  post: (path, json) => request(path, {method: "POST", json}),
  patch: (path, json) => request(path, {method: "PATCH", json}),
  put: (path, json) => request(path, {method: "PUT", json}),
  del: path => request(path, {method: "DELETE"}),
};

// Multipart upload with upload progress (fetch cannot report it): onProgress(fraction, loaded, total).
export function upload(path, form, onProgress) {
  return new Promise((resolve, reject) => {
    const xhr = new XMLHttpRequest();
    xhr.open("POST", "api" + path);
    for (const [k, v] of Object.entries(session.headers())) xhr.setRequestHeader(k, v);
    xhr.upload.onprogress = e => { if (e.lengthComputable) onProgress?.(e.loaded / e.total, e.loaded, e.total); };
    xhr.onerror = () => reject(new ApiError(0, "the upload was interrupted (server unreachable)", path));
    xhr.onload = () => {
      let data = xhr.responseText;
      try { data = JSON.parse(xhr.responseText); } catch { /* text */ }
      if (xhr.status === 401) toSignIn();
      if (xhr.status >= 200 && xhr.status < 300) resolve(data);
      else reject(new ApiError(xhr.status, data && typeof data === "object" ? data.detail : data, path));
    };
    xhr.send(form);
  });
}

// Long work as a job (GET /api/jobs/{id}: state, progress, eta_s, result, error; POST .../cancel).
// A response that is a job (202 with {job_id} or {id, state} under /jobs) is followed until it ends.
// A request made with ?async=true answers 202 with the job itself ({id, kind, state, url: "/api/jobs/ID", ...});
// a server without jobs ignores the parameter and answers with the record at once.
export function jobIdOf(response) {
  if (!response || typeof response !== "object") return null;
  if (typeof response.url === "string" && /\/jobs\/\d+$/.test(response.url) && response.state) return response.id;
  if (response.job_id != null) return response.job_id;
  if (response.job && response.job.id != null) return response.job.id;
  return null;
}

export async function followJob(jobId, onUpdate, {intervalMs = 500, signal} = {}) {
  for (;;) {
    const job = await request(`/jobs/${jobId}`, {signal});
    onUpdate?.(job);
    if (["succeeded", "completed", "done"].includes(job.state)) return job.result;
    if (["failed", "cancelled", "canceled"].includes(job.state)) {
      const err = job.error;  // {status_code, detail}: what the synchronous call would have answered
      throw new ApiError(err?.status_code || 422, err ? err.detail : `the job was ${job.state}${job.message ? ": " + job.message : ""}`, `/jobs/${jobId}`);
    }
    await new Promise(res => setTimeout(res, intervalMs));
  }
}

export const cancelJob = jobId => request(`/jobs/${jobId}/cancel`, {method: "POST"});
