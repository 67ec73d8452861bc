// The live view's page: frames from /events (server-sent events), drawn with plotly.js.
// Nothing here computes results: every number comes from the frame (cosim_master/live/state.py).
"use strict";

const token = new URLSearchParams(window.location.search).get("token") || "";
const config = { displaylogo: false, responsive: true };
const AFMHOT = [[0, "rgb(0,0,0)"], [0.25, "rgb(128,0,0)"], [0.5, "rgb(255,128,0)"],
                [0.75, "rgb(255,255,128)"], [1, "rgb(255,255,255)"]];  // matplotlib afmhot
const RDBU_R = ["#053061", "#2166ac", "#4393c3", "#92c5de", "#d1e5f0", "#f7f7f7", "#fddbc7",
                "#f4a582", "#d6604d", "#b2182b", "#67001f"].map((c, i) => [i / 10, c]);  // RdBu_r
const live = { frames: 0, last: null, stopSent: false };
window.cosimLive = live;  // for whoever inspects the page (and the tests)

function $(id) { return document.getElementById(id); }

function floats(b64) {
  const bin = atob(b64);
  const bytes = new Uint8Array(bin.length);
  for (let i = 0; i < bin.length; i++) bytes[i] = bin.charCodeAt(i);
  return new Float32Array(bytes.buffer);
}

function plain(values) {  // plotly leaves null out; NaN it may not
  return Array.from(values, (v) => (Number.isFinite(v) ? v : null));
}

function duration(s) {
  if (s === null || s === undefined) return "?";
  if (s < 60) return `${s.toFixed(1)} s`;
  const m = Math.floor(s / 60);
  if (m < 60) return `${m} min ${String(Math.round(s - 60 * m)).padStart(2, "0")} s`;
  return `${Math.floor(m / 60)} h ${String(m % 60).padStart(2, "0")} min`;
}

function num(v, digits = 4) { return v === null || v === undefined ? "?" : Number(v).toPrecision(digits); }
function hz(v) { return v === null || v === undefined ? "? Hz" : `${Math.round(v)} Hz`; }
function us(v) { return v === null || v === undefined ? "n/a" : `${(1e6 * v).toFixed(1)} µs`; }

function baseLayout(title, xTitle, yTitle) {
  return { title: { text: title, font: { size: 14 }, x: 0.02, xanchor: "left" },
           margin: { l: 60, r: 20, t: 32, b: 70 },
           xaxis: { title: { text: xTitle }, zeroline: false },
           yaxis: { title: { text: yTitle }, zeroline: false }, uirevision: "keep",
           legend: { orientation: "h", x: 0.5, xanchor: "center", y: -0.2, yanchor: "top" } };
}

function drawImage(id, image, channel, extent, pixels) {
  const div = $(id);
  div.hidden = false;
  const values = floats(image[channel]);
  const z = [];
  for (let j = 0; j < pixels; j++) z.push(plain(values.subarray(j * pixels, (j + 1) * pixels)));
  const step = (extent[1] - extent[0]) / pixels;
  const centres = Array.from({ length: pixels }, (_, i) => extent[0] + (i + 0.5) * step);
  const limits = image.limits[channel];
  const topo = channel === "topography";
  const trace = { type: "heatmap", z, x: centres, y: centres, hoverongaps: false,
                  colorscale: topo ? AFMHOT : RDBU_R,
                  colorbar: { title: { text: topo ? "height (nm)" : "e_z (nm)", side: "right" } } };
  if (limits) { trace.zmin = limits[0]; trace.zmax = limits[1]; }
  const name = topo ? "Topography (−p_z)" : "Deflection (e_z)";
  const layout = baseLayout(`${name}, scan ${image.scan} (${image.direction})`, "x (µm)", "y (µm)");
  layout.margin.b = 48;
  layout.yaxis.scaleanchor = "x";
  layout.xaxis.range = extent; layout.yaxis.range = extent;
  Plotly.react(div, [trace], layout, config);
}

function drawImages(images) {
  const note = $("images-unavailable");
  if (images.unavailable) {
    note.hidden = false; note.textContent = `No images: ${images.unavailable}`;
    return;
  }
  note.hidden = true;
  const [forward, backward] = images.scans;
  // Forward and backward of a channel on one row when there are both.
  document.querySelector(".plots").classList.toggle("paired", Boolean(backward));
  for (const channel of ["topography", "deflection"]) {
    if (forward) drawImage(`${channel}-forward`, forward, channel, images.extent, images.pixels);
    if (backward) drawImage(`${channel}-backward`, backward, channel, images.extent, images.pixels);
    else $(`${channel}-backward`).hidden = true;
  }
}

function drawProfile(profile) {
  const layout = baseLayout("Last line", profile ? profile.x_label : "", "height (nm)");
  layout.yaxis2 = { title: { text: "e_z (nm)" }, overlaying: "y", side: "right", zeroline: false };
  layout.margin.r = 60;
  const data = [];
  if (profile) {
    layout.title.text = `Last line (line ${profile.line})`;
    const x = floats(profile.x), h = floats(profile.height), e = floats(profile.deflection);
    const parts = profile.split === null ? [["", 0, x.length]]
      : [[" trace", 0, profile.split], [" retrace", profile.split, x.length]];
    for (const [label, a, b] of parts) {
      data.push({ type: "scatter", mode: "lines", name: `height${label}`, x: plain(x.subarray(a, b)),
                  y: plain(h.subarray(a, b)) });
      data.push({ type: "scatter", mode: "lines", name: `e_z${label}`, yaxis: "y2",
                  x: plain(x.subarray(a, b)), y: plain(e.subarray(a, b)), line: { dash: "dot" } });
    }
  }
  Plotly.react($("profile"), data, layout, config);
}

function drawTraces(traces, hil) {
  const s = traces.series;
  const tau = s.tau ? plain(floats(s.tau)) : [];
  const series = (name) => (s[name] ? plain(floats(s[name])) : []);
  const rate = baseLayout("Scan rate", "τ (s)", "ε");
  const error = baseLayout("Line error", "τ (s)", "nm");
  if (traces.tau_end !== null) rate.xaxis.range = error.xaxis.range = [0, traces.tau_end];
  Plotly.react($("rate"), [
    { type: "scatter", mode: "lines", name: "ε", x: tau, y: series("eps"), line: { width: 1 } },
    { type: "scatter", mode: "lines", name: "ε̂", x: tau, y: series("eps_hat"), line: { width: 2 } },
  ], rate, config);
  const errData = [{ type: "scatter", mode: "lines", name: "L_e", x: tau, y: series("L_e") }];
  if (traces.e_z_star !== null && traces.e_z_star !== undefined) {
    const end = traces.tau_end !== null ? traces.tau_end : (tau.length ? tau[tau.length - 1] : 1);
    errData.push({ type: "scatter", mode: "lines", name: "e_z*", x: [0, end],
                   y: [traces.e_z_star, traces.e_z_star], line: { dash: "dash", color: "#888" } });
  }
  Plotly.react($("error"), errData, error, config);
  if (hil && s.lateness_max) {
    const div = $("lateness");
    div.hidden = false;
    const layout = baseLayout("Lateness (max per point)", "τ (s)", "µs");
    layout.yaxis.type = "log";
    if (traces.tau_end !== null) layout.xaxis.range = [0, traces.tau_end];
    const lat = plain(floats(s.lateness_max)).map((v) => (v === null ? null : Math.max(v * 1e6, 0.1)));
    const data = [{ type: "scatter", mode: "lines", name: "lateness", x: tau, y: lat }];
    if (hil.deadline_s) {
      const end = tau.length ? tau[tau.length - 1] : 1;
      data.push({ type: "scatter", mode: "lines", name: "deadline", x: [0, end],
                  y: [hil.deadline_s * 1e6, hil.deadline_s * 1e6], line: { dash: "dash", color: "#c62828" } });
    }
    Plotly.react(div, data, layout, config);
  }
}

function drawHil(hil) {
  const panel = $("hil-panel");
  if (!hil) { panel.hidden = true; return; }
  panel.hidden = false;
  const daq = hil.daq || {};
  const safe = hil.safe_state;
  let safeText = "not yet (the run goes on)";
  if (safe) {
    safeText = safe.reached
      ? `reached: ${Object.entries(safe.outputs || {}).map(([k, v]) => `${k} = ${num(v)}`).join(", ")}`
      : `NOT confirmed: ${safe.reason}`;
  }
  const lat = hil.lateness_s;
  const rows = [
    ["rate held", `${hz(hil.rate_hz)} of ${hz(hil.target_rate_hz)}`],
    ["lateness", `p50 ${us(lat.p50)}, p99 ${us(lat.p99)}, max ${us(lat.max)}`],
    ["deadline misses", `${hil.deadline_misses ?? "?"} (${hil.consecutive_misses ?? "?"} in a row now)`],
    ["late steps", `${hil.late_steps ?? "?"} of ${hil.paced_steps ?? "?"}, ${hil.skipped_periods ?? 0} periods skipped`],
    ["deadline", `${us(hil.deadline_s)}; policy: ${hil.policy || "?"}`],
    ["DAQ", `${daq.backend || "?"}${daq.plant ? ` (${daq.plant})` : ""}`],
    ["DAQ state", hil.daq_state],
    ["safe state", safeText],
  ];
  const dl = $("hil");
  dl.replaceChildren(...rows.flatMap(([k, v]) => {
    const dt = document.createElement("dt"); dt.textContent = k;
    const dd = document.createElement("dd"); dd.textContent = v;
    dd.id = `hil-${k.replace(/ /g, "-")}`;
    return [dt, dd];
  }));
}

function drawHeader(frame) {
  $("scenario").textContent = frame.scenario || "cosim";
  $("pattern").textContent = frame.pattern || "";
  const badge = $("state");
  let text = frame.state, kind = frame.state;
  if (frame.state === "running" && (frame.stop_requested || live.stopSent)) { text = "stopping"; kind = "stopping"; }
  if (frame.end) {
    text = `ended: ${frame.end.reason}`;
    kind = frame.end.ok ? "ended" : "failed";
  }
  if (frame.state === "waiting") text = "waiting for the run";
  badge.textContent = text;
  badge.className = `badge ${kind}`;
  $("stop").disabled = frame.state !== "running" || live.stopSent;
}

function drawProgress(frame) {
  const p = frame.progress;
  const fraction = p.fraction === null ? 0 : Math.min(p.fraction, 1);
  $("bar-fill").style.width = `${(100 * fraction).toFixed(1)}%`;
  const lines = p.lines === null ? "" : ` of ${Math.round(p.lines)}`;
  const scan = p.scans > 1 ? `, scan ${p.scan} of ${p.scans} (${p.scan % 2 ? "forward" : "backward"})` : "";
  $("progress").textContent =
    `${(100 * fraction).toFixed(1)} %: line ${p.line ?? "?"}${lines}${scan}; t = ${num(p.t)} s, ` +
    `τ = ${num(p.tau)} s; ${duration(p.elapsed_s)} elapsed, ` +
    `${frame.end ? "done" : `about ${duration(p.left_s)} left`}`;
  const end = $("end");
  if (frame.end) {
    end.hidden = false;
    end.textContent = `The run ended (${frame.end.reason}) after ${frame.end.steps} steps. ` +
      (frame.closed ? (frame.closed.results ? `Results in ${frame.closed.results}.` : (frame.closed.note || ""))
        : "Writing the results…");
  }
  const dropped = $("dropped");
  dropped.hidden = !frame.dropped_rows;
  dropped.textContent = `${frame.dropped_rows} rows are not shown: the run outpaced this view ` +
    "(the run recorded them all; the images here miss them).";
}

function render(frame) {
  live.frames += 1;
  live.last = frame;
  drawHeader(frame);
  if (frame.state === "waiting" || !frame.progress) return;
  drawProgress(frame);
  drawHil(frame.hil);
  drawImages(frame.images);
  drawProfile(frame.profile);
  drawTraces(frame.traces, frame.hil);
}

function connect() {
  const events = new EventSource(`events?token=${encodeURIComponent(token)}`);
  events.onmessage = (message) => {
    const frame = JSON.parse(message.data);
    render(frame);
    if (frame.state === "closed") events.close();  // the server is gone after this
  };
  events.onerror = () => {
    if (live.last && live.last.state === "closed") events.close();
  };
}

$("stop").addEventListener("click", async () => {
  live.stopSent = true;
  $("stop").disabled = true;
  $("state").textContent = "stopping";
  $("state").className = "badge stopping";
  try {
    const answer = await fetch(`stop`, { method: "POST", headers: { "X-Live-Token": token } });
    if (!answer.ok) {
      const body = await answer.json().catch(() => ({}));
      $("state").textContent = `stop refused: ${body.message || answer.status}`;
    }
  } catch (err) {
    $("state").textContent = `stop failed: ${err}`;
  }
});

connect();
