// envgrid dashboard. Everything goes through the HTTP API the CLI uses (proto/openapi.yaml) with the
// admin token, which is asked for once and kept in this browser's localStorage (never in a URL). Live
// state comes from GET /v1/events (Server-Sent Events, read with fetch so the token travels in a
// header); when the stream cannot be had the page polls GET /v1/jobs and GET /v1/workers instead.
"use strict";

const TOKEN_KEY = "envgrid.adminToken";
const $ = (id) => document.getElementById(id);
let token = localStorage.getItem(TOKEN_KEY) || "";
let state = { jobs: [], workers: [] };
let selectedJob = null;
let shownPreviewFor = "";
let liveGeneration = 0;
const selected = new Set();  // job ids ticked in the list, for the bulk actions

async function api(method, path, body) {
  const headers = { Authorization: "Bearer " + token };
  if (body !== undefined) headers["Content-Type"] = "application/json";
  const response = await fetch(path, { method, headers, body: body === undefined ? undefined : JSON.stringify(body) });
  if (response.status === 401) {
    logout("The server refused the token; log in again.");
    throw new Error("unauthorized");
  }
  const type = response.headers.get("Content-Type") || "";
  const data = type.startsWith("application/json") ? await response.json() : null;
  return { status: response.status, data, response };
}

function say(text, isError) {
  const m = $("message");
  m.textContent = text;
  m.className = isError ? "message error" : "message";
}

// ---- login

async function login(candidate) {
  const r = await fetch("/v1/auth/check", { headers: { Authorization: "Bearer " + candidate } });
  if (r.status !== 204) {
    $("login-error").textContent = r.status === 401 ? "That token is not the admin token." : "Server answered " + r.status;
    return;
  }
  token = candidate;
  localStorage.setItem(TOKEN_KEY, token);
  showApp();
}

function logout(reason) {
  token = "";
  localStorage.removeItem(TOKEN_KEY);
  liveGeneration++;
  $("app").hidden = true;
  $("login").hidden = false;
  $("login-error").textContent = reason || "";
}

let ageTimer = null;
function showApp() {
  $("login").hidden = true;
  $("app").hidden = false;
  // Ages tick between events (an unchanged worker is not sent again).
  if (!ageTimer) ageTimer = setInterval(() => token && renderWorkers(), 1000);
  startLive();
}

// ---- live updates: SSE first, polling as the fallback

async function startLive() {
  const generation = ++liveGeneration;
  let failures = 0;
  while (generation === liveGeneration) {
    let gotEvent = false;
    try {
      const r = await fetch("/v1/events", { headers: { Authorization: "Bearer " + token } });
      if (r.status === 401) return logout("The server refused the token; log in again.");
      if (!r.ok || !r.body) throw new Error("events: " + r.status);
      setConnection("live");
      const reader = r.body.getReader();
      const decoder = new TextDecoder();
      let buffer = "";
      while (generation === liveGeneration) {
        const { value, done } = await reader.read();
        if (done) break;
        buffer += decoder.decode(value, { stream: true });
        let end;
        while ((end = buffer.indexOf("\n\n")) >= 0) {
          const lines = buffer.slice(0, end).split("\n");
          buffer = buffer.slice(end + 2);
          const name = (lines.find((l) => l.startsWith("event: ")) || "event: message").slice(7);
          const data = lines.filter((l) => l.startsWith("data: ")).map((l) => l.slice(6)).join("\n");
          if (data) {
            gotEvent = true;
            failures = 0;
            applyEvent(name, JSON.parse(data));
          }
        }
      }
      reader.cancel().catch(() => {});
    } catch (e) {
      failures++;
    }
    if (generation !== liveGeneration) return;
    if (!gotEvent && failures >= 2) {
      await poll(generation);  // returns after a while to try the stream again
      failures = 0;
    } else {
      await sleep(500);
    }
  }
}

async function poll(generation) {
  setConnection("polling");
  for (let i = 0; i < 30 && generation === liveGeneration; i++) {
    try {
      update(await readLists());
    } catch (e) {
      setConnection("server not answering");
    }
    await sleep(2000);
  }
}

// The job list and the workers as the feed gives them (a job's page reads its frames itself).
async function readLists() {
  const [jobs, workers] = await Promise.all([api("GET", "/v1/jobs"), api("GET", "/v1/workers")]);
  for (const j of jobs.data.jobs) delete j.frames;
  return { jobs: stamp(jobs.data.jobs), workers: stamp(workers.data.workers) };
}

// Refresh: the lists read again at once, whatever the stream or the polling is doing.
async function refreshNow() {
  try {
    const lists = await readLists();
    update(lists);
    say(`Refreshed: ${lists.jobs.length} jobs, ${lists.workers.length} workers`);
  } catch (e) {
    say("refresh: the server is not answering", true);
  }
}

function setConnection(text) {
  $("connection").textContent = text;
}

const sleep = (ms) => new Promise((resolve) => setTimeout(resolve, ms));

// The feed sends the whole state once (`state`), then what changed (`changes`): rows that replace the
// ones with their ids or are new (last), and the ids that went away.
function applyEvent(name, data) {
  if (name === "state") return update({ jobs: stamp(data.jobs), workers: stamp(data.workers) });
  if (name !== "changes") return;
  update({
    jobs: merge(state.jobs, stamp(data.jobs), data.removed_jobs),
    workers: merge(state.workers, stamp(data.workers), data.removed_workers),
  });
}

function merge(rows, changed, removed) {
  const gone = new Set(removed);
  const fresh = new Map(changed.map((r) => [r.id, r]));
  const out = [];
  for (const r of rows) {
    if (gone.has(r.id)) continue;
    out.push(fresh.get(r.id) || r);
    fresh.delete(r.id);
  }
  return out.concat([...fresh.values()]);
}

// When each row arrived: a worker's age is its seconds_since_seen then plus the time since.
function stamp(rows) {
  const now = performance.now();
  for (const r of rows) r.receivedAt = now;
  return rows;
}

function update(next) {
  state = next;
  renderJobs();
  renderWorkers();
  if (selectedJob) renderJob();
}

// ---- jobs

// A row is updated in place: its cells change, its buttons are rebuilt only when the job's state
// changes which ones apply (a button replaced under the pointer every second would swallow clicks).
function jobRow(job, tr) {
  if (!tr) {
    tr = document.createElement("tr");
    tr.id = "job-" + job.id;
    tr.innerHTML =
      `<td><input type="checkbox" class="select"></td><td><a href="#" class="open"></a></td><td class="state"></td>` +
      `<td><div class="bar"><span class="done"></span><span class="running"></span><span class="failed"></span></div>` +
      `<span class="tiles"></span></td><td class="learning"></td><td class="created"></td><td class="workers"></td>` +
      `<td class="rate"></td><td class="grid"></td><td class="actions"></td>`;
    tr.querySelector(".open").textContent = job.id;
    const box = tr.querySelector(".select");
    box.checked = selected.has(job.id);
    box.onchange = () => {
      if (box.checked) selected.add(job.id);
      else selected.delete(job.id);
      showSelection();
    };
    tr.querySelector(".open").onclick = (e) => {
      e.preventDefault();
      openJob(job.id);
    };
  }
  tr.dataset.state = job.state;
  tr.dataset.paused = job.paused ? "yes" : "no";
  const waiting = job.tiles_total - job.tiles_done - job.tiles_running - job.tiles_failed;
  const cell = (cls, text) => {
    const c = tr.querySelector("." + cls);
    if (c.textContent !== text) c.textContent = text;
  };
  cell("state", job.state + (job.paused && isActive(job) ? " (paused)" : ""));
  cell("tiles", `${job.tiles_done}/${job.tiles_total}` +
    (job.frames_total > 1 ? `, frames ${job.frames_done}/${job.frames_total}` : ""));
  cell("learning", job.learn_progress === null ? "-" : Math.round(100 * job.learn_progress) + " %");
  cell("created", job.created_at);
  cell("workers", String(job.workers.length));
  cell("rate", String(Math.round(job.samples_per_second)));
  cell("grid", job.grid && job.grid.cache_hit ? "cache hit" : job.grid && job.grid.digest ? "learned" : "-");
  const bar = tr.querySelector(".bar");
  bar.title = `${job.tiles_done} done, ${job.tiles_running} running, ${job.tiles_failed} failed, ${waiting} waiting`;
  // Widths through the CSSOM: the page's Content-Security-Policy allows no inline style attributes.
  const total = Math.max(1, job.tiles_total);
  for (const [cls, n] of [["done", job.tiles_done], ["running", job.tiles_running], ["failed", job.tiles_failed]])
    bar.querySelector("." + cls).style.width = (100 * n) / total + "%";
  const actions = tr.querySelector(".actions");
  const key = actionsKey(job);
  if (actions.dataset.key !== key) {
    actions.dataset.key = key;
    actions.replaceChildren();
    addJobActions(job, actions);
  }
  return tr;
}

// A job that has not ended (completed, failed, canceled).
const isActive = (job) => ["queued", "learning", "rendering", "assembling"].includes(job.state);

function actionsKey(job) {
  return [job.state, job.paused, job.tiles_failed > 0].join("/");
}

// The buttons a job's state allows, in the list and on the job's page.
function addJobActions(job, container) {
  const active = isActive(job);
  const add = (label, cls, action) => addButton(container, label, cls, action);
  if (active && !job.paused) add("Pause", "act-pause", () => jobAction(job.id, "pause"));
  if (active && job.paused) add("Resume", "act-resume", () => jobAction(job.id, "resume"));
  if (active) add("Cancel", "act-cancel", () => jobAction(job.id, "cancel"));
  if (job.tiles_failed > 0 || job.state === "failed") add("Requeue failed", "act-requeue", () => jobAction(job.id, "requeue-failed"));
  if (!active) add("Delete", "act-delete", () => deleteJob(job.id));
}

function renderJobs() {
  const filter = $("job-filter").value;
  const body = $("jobs").querySelector("tbody");
  const rows = [];
  for (const job of state.jobs.slice().reverse()) {
    const active = isActive(job);
    if (filter === "active" && !(active && !job.paused)) continue;
    if (filter === "paused" && !job.paused) continue;
    if (filter && !["active", "paused"].includes(filter) && job.state !== filter) continue;
    rows.push(jobRow(job, document.getElementById("job-" + job.id)));
  }
  // Same rows in the same order: nothing moves; otherwise the body takes the new list.
  if (rows.length !== body.children.length || rows.some((r, k) => body.children[k] !== r)) body.replaceChildren(...rows);
  // A job that left the list (deleted, or filtered out) leaves the selection.
  const shown = new Set(rows.map((r) => r.id.slice(4)));
  for (const id of [...selected]) if (!shown.has(id)) selected.delete(id);
  for (const r of rows) r.querySelector(".select").checked = selected.has(r.id.slice(4));
  showSelection();
}

function showSelection() {
  $("bulk-count").textContent = `${selected.size} selected`;
  const rows = $("jobs").querySelector("tbody").children;
  $("select-all").checked = rows.length > 0 && selected.size === rows.length;
  for (const b of $("bulk").querySelectorAll("button")) b.disabled = selected.size === 0;
}

function selectAllShown(on) {
  for (const r of $("jobs").querySelector("tbody").children) {
    if (on) selected.add(r.id.slice(4));
    else selected.delete(r.id.slice(4));
    r.querySelector(".select").checked = on;
  }
  showSelection();
}

// One action on every selected job, one request each (the API the CLI's `job ACTION` uses), then
// how many applied and why the others did not.
const PAST = { pause: "Paused", resume: "Resumed", cancel: "Canceled", "requeue-failed": "Requeued failed tasks of", delete: "Deleted" };
async function bulkAction(verb) {
  const ids = [...$("jobs").querySelector("tbody").children].map((r) => r.id.slice(4)).filter((id) => selected.has(id));
  if (ids.length === 0) return;
  if (verb === "delete" && !confirm(`Delete ${ids.length} job(s)? Their records and tiles go; assets stay until retention.`)) return;
  const refused = [];
  let applied = 0, tasks = 0;
  for (const id of ids) {
    const r = verb === "delete" ? await api("DELETE", `/v1/jobs/${id}`) : await api("POST", `/v1/jobs/${id}/${verb}`);
    if (r.status === 200) {
      applied++;
      if (verb === "requeue-failed") tasks += r.data.tasks_requeued;
    } else {
      refused.push(`${id}: ${r.data ? r.data.error : r.status}`);
    }
  }
  const requeued = verb === "requeue-failed" ? ` (${tasks} task(s) requeued)` : "";
  say(`${PAST[verb]} ${applied} of ${ids.length} selected jobs${requeued}` + (refused.length ? `; not applied: ${refused.join("; ")}` : ""),
    refused.length > 0);
  if (verb === "delete") for (const id of ids) selected.delete(id);
  showSelection();
}

async function jobAction(id, verb) {
  const r = await api("POST", `/v1/jobs/${id}/${verb}`);
  if (r.status !== 200) return say(`${verb} ${id}: ${r.data ? r.data.error : r.status}`, true);
  say(verb === "requeue-failed" ? `Requeued ${r.data.tasks_requeued} failed task(s) of ${id}` : `${verb}: ${id}`);
}

async function deleteJob(id) {
  if (!confirm(`Delete job ${id}? Its record and tiles go; assets stay until retention.`)) return;
  const r = await api("DELETE", `/v1/jobs/${id}`);
  if (r.status !== 200) return say(`delete ${id}: ${r.data ? r.data.error : r.status}`, true);
  say(`Deleted 1 job: ${id}`);
  if (selectedJob === id) closeJob();
}

// ---- one job

function openJob(id) {
  selectedJob = id;
  shownPreviewFor = "";
  followFrame = true;
  shownFrame = null;
  $("tile-info").textContent = "";
  $("jobs-view").hidden = true;
  $("job-view").hidden = false;
  renderJob();
}

function closeJob() {
  selectedJob = null;
  $("job-view").hidden = true;
  $("jobs-view").hidden = false;
}

// A range job's page shows one frame: the one rendering now (followed as the range goes on) until
// another is picked. The feed's job rows carry no per-frame list; the page reads it from the job.
let followFrame = true;
let shownFrame = null;
let framesInFlight = false;
async function pickFrame(job) {
  const pick = $("frame-pick");
  if (!(job.frames_total > 1)) {
    pick.hidden = true;
    shownFrame = null;
    return job;
  }
  if (!framesInFlight) {
    framesInFlight = true;
    try {
      const r = await api("GET", `/v1/jobs/${job.id}`);
      if (r.status === 200 && selectedJob === job.id) {
        const frames = r.data.frames;
        if (followFrame || !frames.some((f) => f.frame === shownFrame)) {
          const now = frames.find((f) => f.state === "active" || f.state === "assembling") || frames[frames.length - 1];
          shownFrame = now.frame;
        }
        const select = $("frame-select");
        const options = frames.map((f) => [String(f.frame), `${f.frame}: ${f.state}, ${f.tiles_done}/${f.tiles_total} tiles` +
          (f.estimated_rel_mse === null ? "" : `, relMSE ${f.estimated_rel_mse.toPrecision(3)}`)]);
        if (select.options.length !== options.length || options.some(([v, t], k) => select.options[k].value !== v || select.options[k].text !== t))
          select.replaceChildren(...options.map(([v, t]) => new Option(t, v)));
        select.value = String(shownFrame);
        const frame = frames.find((f) => f.frame === shownFrame);
        job = { ...job, tiles_done: frame.tiles_done, tiles_total: frame.tiles_total, frame_state: frame.state };
      }
    } finally {
      framesInFlight = false;
    }
  }
  pick.hidden = false;
  return job;
}

let tasksInFlight = false;
async function renderJob() {
  let job = state.jobs.find((j) => j.id === selectedJob);
  if (!job) return;
  const estimate = job.estimated_rel_mse === null || job.estimated_rel_mse === undefined ? ""
    : `, estimated relMSE ${job.estimated_rel_mse.toPrecision(3)}`;
  const pixels = job.pixels_total ? `${job.pixels_converged}/${job.pixels_total} pixels converged, ` : "";
  $("job-title").textContent = `${job.id}: ${job.state}${job.paused ? " (paused)" : ""}, ${pixels}${job.tiles_done}/${job.tiles_total} tiles${estimate}`;
  const actions = $("job-actions");
  actions.dataset.paused = job.paused ? "yes" : "no";
  actions.dataset.state = job.state;
  if (actions.dataset.key !== job.id + actionsKey(job)) {
    actions.dataset.key = job.id + actionsKey(job);
    actions.replaceChildren();
    addJobActions(job, actions);
  }
  $("job-params").textContent = JSON.stringify(job.request, null, 2) +
    (job.errors.length ? "\n\nerrors:\n" + job.errors.map((e) => `${e.task} ${e.worker}: ${e.message}`).join("\n") : "");
  // A range job: the frame shown, and its own tile counts.
  const shown = await pickFrame(job);
  if (!shown || selectedJob !== job.id) return;
  job = shown;
  const frameQuery = shownFrame === null ? "" : `frame=${shownFrame}&`;
  const previewKey = `${job.id}:${shownFrame}:${job.tiles_done}:${job.state}`;
  if (previewKey !== shownPreviewFor) {
    shownPreviewFor = previewKey;
    // A thumbnail as wide as the page shows it (the server keeps the last one until another tile is in).
    const r = await api("GET", `/v1/jobs/${job.id}/preview.png?${frameQuery}width=${Math.min(640, job.request.width)}`);
    if (r.response.ok) {
      const blob = await r.response.blob();
      const img = $("preview");
      if (img.src) URL.revokeObjectURL(img.src);
      img.src = URL.createObjectURL(blob);
      img.dataset.tiles = String(job.tiles_done);
      img.dataset.frame = shownFrame === null ? "" : String(shownFrame);
      $("preview-caption").textContent = (shownFrame === null ? "" : `frame ${shownFrame}: `) +
        `preview after ${job.tiles_done} of ${job.tiles_total} tiles`;
    }
    drawEstimate(job);
  }
  if (tasksInFlight) return;
  tasksInFlight = true;
  try {
    const r = await api("GET", `/v1/jobs/${job.id}/tasks${shownFrame === null ? "" : "?frame=" + shownFrame}`);
    if (r.status === 200) drawTiles(job, r.data.tasks);
  } finally {
    tasksInFlight = false;
  }
}

// The shown frame's estimate series (GET /v1/jobs/{id}: estimate_series), relMSE on a log scale
// against seconds since the job started: it falls from 1 (nothing rendered) to the frame's estimate.
let seriesInFlight = false;
async function drawEstimate(job) {
  if (seriesInFlight) return;
  seriesInFlight = true;
  try {
    const r = await api("GET", `/v1/jobs/${job.id}`);
    if (r.status !== 200 || selectedJob !== job.id) return;
    const frames = r.data.frames || [];
    const frame = frames.find((f) => f.frame === (shownFrame === null ? 0 : shownFrame)) || frames[0];
    const plot = $("estimate-plot");
    const points = frame ? frame.estimate_series : [];
    plot.dataset.points = String(points.length);
    if (!points.length) {
      plot.replaceChildren();
      $("estimate-caption").textContent = "";
      return;
    }
    const w = 320, h = 120, pad = 24;
    const tMax = Math.max(1e-3, points[points.length - 1].seconds);
    const lo = Math.log10(Math.max(1e-6, Math.min(...points.map((p) => p.estimated_rel_mse))));
    const hi = Math.max(lo + 1, 0);
    const xy = points.map((p) => [pad + (w - 2 * pad) * p.seconds / tMax,
      h - pad - (h - 2 * pad) * (Math.log10(Math.max(1e-6, p.estimated_rel_mse)) - lo) / (hi - lo)]);
    const ns = "http://www.w3.org/2000/svg";
    const line = document.createElementNS(ns, "polyline");
    line.setAttribute("points", xy.map(([x, y]) => `${x.toFixed(1)},${y.toFixed(1)}`).join(" "));
    const label = (x, y, text) => {
      const t = document.createElementNS(ns, "text");
      t.setAttribute("x", x);
      t.setAttribute("y", y);
      t.textContent = text;
      return t;
    };
    plot.replaceChildren(line, label(2, pad - 8, `relMSE 1e${hi.toFixed(0)}`), label(2, h - 4, `1e${lo.toFixed(1)}`),
      label(w - pad - 30, h - 4, `${tMax.toFixed(1)} s`));
    const last = points[points.length - 1];
    $("estimate-caption").textContent = `estimated relMSE ${last.estimated_rel_mse.toPrecision(3)} with ` +
      `${frame.pixels_converged} of ${frame.pixels_total} pixels converged`;
  } finally {
    seriesInFlight = false;
  }
}

function drawTiles(job, tasks) {
  const map = $("tile-map");
  const width = job.request.width, height = job.request.height;
  const scale = Math.min(1, 480 / width);
  map.style.width = width * scale + "px";
  map.style.height = height * scale + "px";
  map.replaceChildren();
  for (const t of tasks) {
    if (t.kind !== "tile") continue;
    const d = document.createElement("div");
    d.className = "tile s-" + t.state;
    d.dataset.state = t.state;
    d.style.left = t.rect.x0 * scale + "px";
    d.style.top = t.rect.y0 * scale + "px";
    d.style.width = (t.rect.x1 - t.rect.x0) * scale + "px";
    d.style.height = (t.rect.y1 - t.rect.y0) * scale + "px";
    d.title = `${t.id}: ${t.state}`;
    d.onclick = () => {
      const heartbeat = t.seconds_since_heartbeat === undefined ? "" : `, last heartbeat ${Math.round(t.seconds_since_heartbeat)} s ago`;
      const failed = (t.failures || []).map((f) => `\n  failed on ${f.worker_id} at ${f.at}: ${f.message}`).join("");
      $("tile-info").textContent = `${t.id}: ${t.state}, worker ${t.worker_id || "-"}, attempts ${t.attempts}, ` +
        `${t.seconds.toFixed(2)} s${heartbeat}${failed}`;
    };
    map.appendChild(d);
  }
}

async function download(path, name) {
  const r = await api("GET", path);
  if (!r.response.ok) return say(`${name}: ${r.data ? r.data.error : r.status}`, true);
  const a = document.createElement("a");
  a.href = URL.createObjectURL(await r.response.blob());
  a.download = name;
  a.click();
  URL.revokeObjectURL(a.href);
}

// ---- workers

function renderWorkers() {
  const body = $("workers").querySelector("tbody");
  const rows = [];
  for (const w of state.workers) {
    let tr = document.getElementById("worker-" + w.id);
    if (!tr) {
      tr = document.createElement("tr");
      tr.id = "worker-" + w.id;
      tr.innerHTML = `<td class="name"></td><td class="version"></td><td class="threads"></td><td class="seen"></td>` +
        `<td class="task"></td><td class="done"></td><td class="failed"></td><td class="state"></td><td class="actions"></td>`;
    }
    tr.dataset.draining = w.draining ? "yes" : "no";
    const cell = (cls, text) => {
      const c = tr.querySelector("." + cls);
      if (c.textContent !== text) c.textContent = text;
    };
    cell("name", `${w.name} (${w.id})`);
    cell("version", w.version || "-");
    cell("threads", String(w.threads));
    cell("seen", `${Math.round(w.seconds_since_seen + (performance.now() - w.receivedAt) / 1000)} s ago`);
    cell("task", w.current_task || "-");
    cell("done", String(w.tasks_done));
    cell("failed", String(w.tasks_failed));
    cell("state", w.draining ? "draining" : "working");
    const actions = tr.querySelector(".actions");
    if (actions.dataset.key !== String(w.draining)) {
      actions.dataset.key = String(w.draining);
      actions.replaceChildren();
      if (!w.draining) addButton(actions, "Drain", "act-drain", async () => {
        const r = await api("POST", `/v1/workers/${w.id}/drain`);
        say(r.status === 200 ? `Draining ${w.name}: it finishes its task, then exits` : `drain: ${r.data.error}`, r.status !== 200);
      });
      addButton(actions, "Remove", "act-remove", async () => {
        if (!confirm(`Remove worker ${w.name}? Its running task goes back to the queue.`)) return;
        const r = await api("DELETE", `/v1/workers/${w.id}`);
        say(r.status === 200 ? `Removed ${w.name}; ${r.data.tasks_requeued} task(s) requeued` : `remove: ${r.data.error}`,
          r.status !== 200);
      });
    }
    rows.push(tr);
  }
  if (rows.length !== body.children.length || rows.some((r, k) => body.children[k] !== r)) body.replaceChildren(...rows);
}

function addButton(container, label, cls, action) {
  const b = document.createElement("button");
  b.type = "button";
  b.textContent = label;
  b.className = cls;
  b.onclick = action;
  container.appendChild(b);
}


// ---- wiring

function showTab(name) {
  for (const t of ["jobs", "workers"]) $("tab-" + t).classList.toggle("active", t === name);
  $("workers-view").hidden = name !== "workers";
  $("jobs-view").hidden = name !== "jobs" || selectedJob !== null;
  $("job-view").hidden = name !== "jobs" || selectedJob === null;
}

window.addEventListener("DOMContentLoaded", () => {
  $("login-form").onsubmit = (e) => {
    e.preventDefault();
    login($("token").value.trim());
  };
  $("logout").onclick = () => logout("");
  $("refresh").onclick = refreshNow;
  $("tab-jobs").onclick = () => showTab("jobs");
  $("tab-workers").onclick = () => showTab("workers");
  $("job-filter").onchange = renderJobs;
  $("select-all").onchange = (e) => selectAllShown(e.target.checked);
  for (const b of $("bulk").querySelectorAll("button")) b.onclick = () => bulkAction(b.dataset.verb);
  $("back").onclick = closeJob;
  $("frame-select").onchange = (e) => {
    followFrame = false;
    shownFrame = Number(e.target.value);
    renderJob();
  };
  $("download-exr").onclick = (e) => {
    e.preventDefault();
    download(`/v1/jobs/${selectedJob}/image.exr`, `${selectedJob}.exr`);
  };
  $("download-preview").onclick = (e) => {
    e.preventDefault();
    download(`/v1/jobs/${selectedJob}/preview.png`, `${selectedJob}.png`);
  };
  if (token) showApp();
});
