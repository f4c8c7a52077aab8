// The spall page: a form built from /v1/bearings and /v1/presets, a job followed live (progress
// from /events, the waveform from /series), its envelope spectrum and verdict, an upload of a
// recording, and the recent jobs. Plain browser APIs only; every call goes to this server's /v1.
"use strict";

const $ = (id) => document.getElementById(id);
const KEY_STORE = "spall.api_key";
let presets = [];
// The channel the waveform and the spectrum show: the housing accelerometer's when the preset has one.
let shownChannel = "accel_y";
let currentJob = null;

// ---- the API, with the key when one is set -------------------------------------------------

function apiKey() {
  return sessionStorage.getItem(KEY_STORE) || "";
}

async function api(path, options = {}) {
  const headers = new Headers(options.headers || {});
  const key = apiKey();
  if (key) headers.set("Authorization", "Bearer " + key);
  const response = await fetch(path, { ...options, headers });
  if (response.status === 401) {
    $("key-panel").hidden = false;
    $("key-reason").textContent = key
      ? "The server refused this key (unknown, revoked or malformed). Enter another."
      : "This server asks for an API key (spall keys create makes one).";
  }
  return response;
}

async function problemOf(response) {
  try {
    return await response.json();
  } catch (_) {
    return { title: response.status + " " + response.statusText, errors: [] };
  }
}

// ---- problems next to the fields they name --------------------------------------------------

function clearProblems(form) {
  form.querySelectorAll(".problem").forEach((el) => (el.textContent = ""));
  form.querySelectorAll("[aria-invalid]").forEach((el) => el.removeAttribute("aria-invalid"));
}

function showProblem(form, problem, fallback) {
  clearProblems(form);
  const unplaced = [];
  for (const error of problem.errors || []) {
    const slot = form.querySelector(`.problem[data-for="${CSS.escape(error.pointer)}"]`);
    if (slot) {
      slot.textContent = error.message;
      const input = form.querySelector(`[data-pointer="${CSS.escape(error.pointer)}"]`);
      if (input) input.setAttribute("aria-invalid", "true");
    } else {
      unplaced.push((error.pointer ? error.pointer + ": " : "") + error.message);
    }
  }
  const detail = problem.detail ? " " + problem.detail : "";
  fallback.textContent = (problem.title || "refused") + "." + detail + (unplaced.length ? " " + unplaced.join("; ") : "");
}

// ---- the form -------------------------------------------------------------------------------

function setPointer(target, pointer, value) {
  const parts = pointer.split("/").slice(1);
  let node = target;
  parts.slice(0, -1).forEach((p) => (node = node[p] = node[p] || {}));
  node[parts[parts.length - 1]] = value;
}

function getPointer(source, pointer) {
  return pointer.split("/").slice(1).reduce((node, p) => (node == null ? undefined : node[p]), source);
}

function fillFromPreset(name) {
  const preset = presets.find((p) => p.name === name);
  $("preset-title").textContent = preset ? preset.title : "";
  const fields = document.querySelectorAll("#simulate-form [data-pointer]");
  fields.forEach((el) => delete el.dataset.dirty);
  if (!preset) return;
  const r = preset.request;
  const size = getPointer(r, "/fault/size");
  const values = {
    "/bearing/designation": getPointer(r, "/bearing/designation"),
    "/operating/shaft_speed_rpm": getPointer(r, "/operating/shaft_speed_rpm"),
    "/operating/radial_load_n": getPointer(r, "/operating/radial_load_n"),
    "/fault/location": getPointer(r, "/fault/location"),
    "/fault/size/size_mm": size && (size.size_mm ?? (size.stages_mm && size.stages_mm[0]) ?? size.from_mm),
  };
  fields.forEach((el) => {
    const v = values[el.dataset.pointer];
    if (v !== undefined && v !== null) el.value = String(v);
  });
}

function buildRequest() {
  const preset = $("preset").value;
  const request = preset ? { preset } : {};
  document.querySelectorAll("#simulate-form [data-pointer]").forEach((el) => {
    const pointer = el.dataset.pointer;
    if (pointer === "/preset") return;
    // With a preset, only what the user changed overrides it; the duration is always sent.
    if (preset && !el.dataset.dirty && pointer !== "/output/duration_s") return;
    if (el.value === "") return;
    const value = el.type === "number" ? Number(el.value) : el.value;
    if (pointer === "/fault/size/size_mm") {
      if ($("location").value === "none") return;
      setPointer(request, "/fault/size/law", "constant");
    }
    setPointer(request, pointer, value);
  });
  return request;
}

async function submitSimulation(event) {
  event.preventDefault();
  const form = $("simulate-form");
  clearProblems(form);
  $("simulate").disabled = true;
  const chosen = presets.find((p) => p.name === $("preset").value);
  const presetChannels = (chosen && getPointer(chosen.request, "/output/channels")) || [];
  shownChannel = presetChannels.includes("accel_sensor") ? "accel_sensor" : "accel_y";
  try {
    const response = await api("/v1/simulations", {
      method: "POST",
      headers: { "Content-Type": "application/json" },
      body: JSON.stringify(buildRequest()),
    });
    if (response.status !== 202) {
      showProblem(form, await problemOf(response), $("simulate-problem"));
      return;
    }
    const job = await response.json();
    watch(job.id);
    loadRecent();
  } catch (e) {
    $("simulate-problem").textContent = "The server could not be reached: " + e.message;
  } finally {
    $("simulate").disabled = false;
  }
}

// ---- a job, followed live -------------------------------------------------------------------

/// Reads a streamed body line by line.
async function forEachLine(response, onLine) {
  const reader = response.body.getReader();
  const decoder = new TextDecoder();
  let buffer = "";
  for (;;) {
    const { value, done } = await reader.read();
    if (done) break;
    buffer += decoder.decode(value, { stream: true });
    let newline;
    while ((newline = buffer.indexOf("\n")) >= 0) {
      const line = buffer.slice(0, newline).replace(/\r$/, "");
      buffer = buffer.slice(newline + 1);
      if (onLine(line) === false) {
        reader.cancel();
        return;
      }
    }
  }
  if (buffer) onLine(buffer);
}

/// Progress from the Server-Sent Events of the job (fetch, so the key can go in a header).
async function followEvents(id, job) {
  const response = await api(`/v1/simulations/${id}/events`, { headers: { Accept: "text/event-stream" } });
  if (!response.ok) return;
  let event = "message";
  let data = "";
  await forEachLine(response, (line) => {
    if (job !== currentJob) return false;
    if (line.startsWith("event:")) event = line.slice(6).trim();
    else if (line.startsWith("data:")) data += line.slice(5).trim();
    else if (line === "") {
      if (data) onEvent(event, JSON.parse(data), job);
      event = "message";
      data = "";
    }
    return true;
  });
}

function onEvent(event, data, job) {
  if (event === "progress") {
    $("job-status").textContent = data.status + (data.eta_s != null ? `, about ${Math.ceil(data.eta_s)} s left` : "");
    $("job-progress").value = data.progress || 0;
  } else if (event === "done") {
    $("job-progress").value = 1;
    $("job-status").textContent = data.status || "succeeded";
    if ((data.status || "succeeded") === "succeeded") {
      showResult(job.id).catch((e) => ($("job-problem").textContent = "The result could not be shown: " + e.message));
    }
  } else if (event === "error") {
    $("job-status").textContent = "failed";
    $("job-problem").textContent = (data.title || "failed") + (data.detail ? ": " + data.detail : "");
  }
}

/// The waveform, drawn as chunks arrive: one min/max stroke per canvas column.
async function followSeries(id, job) {
  const canvas = $("waveform");
  const ctx = canvas.getContext("2d");
  const width = canvas.width;
  const height = canvas.height;
  ctx.fillStyle = "#ffffff";
  ctx.fillRect(0, 0, width, height);
  const response = await api(`/v1/simulations/${id}/series?format=ndjson&channels=${shownChannel}`);
  if (!response.ok) return;
  let expected = 1;
  let scale = 0;
  let channel = shownChannel;
  const lows = new Float64Array(width).fill(Infinity);
  const highs = new Float64Array(width).fill(-Infinity);
  let seen = 0;
  const redraw = () => {
    ctx.fillStyle = "#ffffff";
    ctx.fillRect(0, 0, width, height);
    ctx.strokeStyle = "#e2e6ea";
    ctx.beginPath();
    ctx.moveTo(0, height / 2);
    ctx.lineTo(width, height / 2);
    ctx.stroke();
    ctx.strokeStyle = "#1f5fa8";
    ctx.beginPath();
    for (let x = 0; x < width; x++) {
      if (lows[x] > highs[x]) continue;
      ctx.moveTo(x + 0.5, height / 2 - (highs[x] / scale) * (height / 2 - 4));
      ctx.lineTo(x + 0.5, height / 2 - (lows[x] / scale) * (height / 2 - 4) + 1);
    }
    ctx.stroke();
  };
  await forEachLine(response, (line) => {
    if (job !== currentJob) return false;
    if (!line) return true;
    const message = JSON.parse(line);
    if (message.type === "header") {
      expected = Math.max(1, message.samples_expected);
      channel = message.channels[0];
      $("waveform-caption").textContent = `waveform of ${channel} (${message.units[channel]}) as it arrives`;
    } else if (message.type === "chunk") {
      for (const v of message.samples[channel]) {
        const x = Math.min(width - 1, Math.floor((seen / expected) * width));
        if (v < lows[x]) lows[x] = v;
        if (v > highs[x]) highs[x] = v;
        scale = Math.max(scale, Math.abs(v) * 1.05);
        seen++;
      }
      redraw();
      canvas.dataset.samples = String(seen);
    }
    return true;
  });
}

function watch(id) {
  const job = { id };
  currentJob = job;
  $("job-panel").hidden = false;
  $("result").hidden = true;
  $("job-id").textContent = id;
  $("job-status").textContent = "queued";
  $("job-progress").value = 0;
  $("job-problem").textContent = "";
  followEvents(id, job).catch((e) => ($("job-problem").textContent = "Lost the event stream: " + e.message));
  followSeries(id, job).catch((e) => ($("job-problem").textContent = "Lost the signal stream: " + e.message));
}

function indicatorList(target, indicators) {
  const t = indicators; // the time-domain statistics sit at the top level
  const rows = [
    ["RMS", t.rms_m_s2.toPrecision(3) + " m/s²"],
    ["peak", t.peak_m_s2.toPrecision(3) + " m/s²"],
    ["crest factor", t.crest_factor.toFixed(2)],
    ["kurtosis", t.kurtosis.toFixed(2)],
  ];
  if (indicators.velocity) {
    rows.push(["velocity RMS", indicators.velocity.rms_mm_s.toPrecision(3) + " mm/s"]);
    rows.push(["ISO zone", indicators.velocity.iso_20816_3.zone]);
  }
  target.replaceChildren(
    ...rows.flatMap(([name, value]) => {
      const dt = document.createElement("dt");
      dt.textContent = name;
      const dd = document.createElement("dd");
      dd.textContent = value;
      return [dt, dd];
    })
  );
}

function showVerdict(analysis, verdictEl, scoreEl, indicatorsEl) {
  const d = analysis.diagnosis;
  verdictEl.textContent = d.verdict;
  const family = d.families.find((f) => f.family === d.verdict);
  scoreEl.textContent = family ? `(score ${family.score.toFixed(1)})` : "";
  indicatorList(indicatorsEl, analysis.indicators);
}

async function showImage(img, response) {
  if (!response.ok) return;
  const blob = await response.blob();
  if (img.src.startsWith("blob:")) URL.revokeObjectURL(img.src);
  img.src = URL.createObjectURL(blob);
}

async function showResult(id) {
  const response = await api(`/v1/simulations/${id}/spectrum?channel=${shownChannel}`);
  if (!response.ok) {
    const problem = await problemOf(response);
    $("job-problem").textContent = problem.title + (problem.detail ? ": " + problem.detail : "");
    return;
  }
  const analysis = await response.json();
  showVerdict(analysis, $("verdict"), $("verdict-score"), $("indicators"));
  $("result").hidden = false;
  await showImage($("envelope-plot"), await api(`/v1/simulations/${id}/plot?kind=envelope&channel=${shownChannel}`));
}

async function download(button) {
  if (!currentJob) return;
  const response = await api(`/v1/simulations/${currentJob.id}/${button.dataset.download}`);
  if (!response.ok) {
    $("job-problem").textContent = (await problemOf(response)).title;
    return;
  }
  const link = document.createElement("a");
  link.href = URL.createObjectURL(await response.blob());
  link.download = currentJob.id + button.dataset.name;
  link.click();
  setTimeout(() => URL.revokeObjectURL(link.href), 10000);
}

// ---- a recording ----------------------------------------------------------------------------

const MEDIA = { mat: "application/x-matlab-data", csv: "text/csv", tsv: "text/tab-separated-values", wav: "audio/wav" };

async function submitAnalysis(event) {
  event.preventDefault();
  const form = $("analyse-form");
  clearProblems(form);
  $("analysis").hidden = true;
  const file = $("file").files[0];
  if (!file) {
    $("analyse-problem").textContent = "Choose a recording first.";
    return;
  }
  const extension = file.name.split(".").pop().toLowerCase();
  const media = MEDIA[extension];
  if (!media) {
    $("analyse-problem").textContent = `A .${extension} file cannot be read: .mat, .csv or .wav.`;
    return;
  }
  const query = new URLSearchParams({
    bearing: $("a-bearing").value,
    shaft_speed_rpm: $("a-speed").value,
    unit: $("a-unit").value,
  });
  if ($("a-rate").value) query.set("sample_rate_hz", $("a-rate").value);
  const selector = $("a-variable").value.trim();
  if (selector) query.set(extension === "mat" ? "variable" : "column", selector);
  $("analyse").disabled = true;
  $("analyse-problem").textContent = "Analysing…";
  try {
    const body = await file.arrayBuffer();
    const post = (accept) =>
      api("/v1/analyses?" + query, { method: "POST", headers: { "Content-Type": media, Accept: accept }, body });
    const response = await post("application/json");
    if (!response.ok) {
      showProblem(form, await problemOf(response), $("analyse-problem"));
      return;
    }
    $("analyse-problem").textContent = "";
    showVerdict(await response.json(), $("upload-verdict"), $("upload-score"), $("upload-indicators"));
    $("analysis").hidden = false;
    await showImage($("upload-plot"), await post("image/svg+xml"));
  } catch (e) {
    $("analyse-problem").textContent = "The server could not be reached: " + e.message;
  } finally {
    $("analyse").disabled = false;
  }
}

// ---- recent jobs ----------------------------------------------------------------------------

function describe(request) {
  const r = request || {};
  const bearing = getPointer(r, "/bearing/designation") || "custom bearing";
  const rpm = getPointer(r, "/operating/shaft_speed_rpm");
  const location = getPointer(r, "/fault/location") || "none";
  return `${bearing}, ${rpm} rpm, ${location === "none" ? "healthy" : location + " fault"}`;
}

async function loadRecent() {
  const response = await api("/v1/simulations?limit=20");
  if (!response.ok) return;
  const list = await response.json();
  const rows = list.items.map((job) => {
    const tr = document.createElement("tr");
    const cells = [new Date(job.created_at).toLocaleString(), job.status, describe(job.request)];
    cells.forEach((text) => {
      const td = document.createElement("td");
      td.textContent = text;
      tr.appendChild(td);
    });
    const td = document.createElement("td");
    const open = document.createElement("button");
    open.type = "button";
    open.textContent = "Open";
    open.setAttribute("aria-label", "Open simulation " + job.id);
    open.addEventListener("click", () => watch(job.id));
    td.appendChild(open);
    tr.appendChild(td);
    return tr;
  });
  document.querySelector("#recent tbody").replaceChildren(...rows);
}

// ---- start ----------------------------------------------------------------------------------

async function loadCatalog() {
  const [bearings, presetList] = await Promise.all([api("/v1/bearings"), api("/v1/presets")]);
  if (!bearings.ok || !presetList.ok) return false;
  const items = (await bearings.json()).items;
  const option = (value, text) => {
    const o = document.createElement("option");
    o.value = value;
    o.textContent = text;
    return o;
  };
  $("bearing").replaceChildren(
    ...items.filter((b) => b.simulatable).map((b) => option(b.designation, `${b.designation} (${b.manufacturer})`))
  );
  $("bearing").value = "UER204";
  $("a-bearing").replaceChildren(...items.map((b) => option(b.designation, `${b.designation} (${b.manufacturer})`)));
  $("a-bearing").value = "6205-2RS JEM";
  presets = (await presetList.json()).items;
  $("preset").append(...presets.map((p) => option(p.name, p.name)));
  return true;
}

async function start() {
  $("key-form").addEventListener("submit", async (event) => {
    event.preventDefault();
    sessionStorage.setItem(KEY_STORE, $("api-key").value.trim());
    if (await loadCatalog()) {
      $("key-panel").hidden = true;
      loadRecent();
    }
  });
  $("preset").addEventListener("change", () => fillFromPreset($("preset").value));
  document.querySelectorAll("#simulate-form [data-pointer]").forEach((el) =>
    el.addEventListener("input", () => (el.dataset.dirty = "1"))
  );
  $("simulate-form").addEventListener("submit", submitSimulation);
  $("analyse-form").addEventListener("submit", submitAnalysis);
  $("refresh").addEventListener("click", loadRecent);
  $("cancel").addEventListener("click", async () => {
    if (currentJob) await api(`/v1/simulations/${currentJob.id}`, { method: "DELETE" });
  });
  document.querySelectorAll("[data-download]").forEach((b) => b.addEventListener("click", () => download(b)));
  if (await loadCatalog()) loadRecent();
  document.body.dataset.ready = "1";
}

start();
