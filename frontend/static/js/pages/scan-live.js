// Live scan view: Stop always in reach, state and progress, force and lateral-offset plots, the live
// ultrasound frame with the detected spinous process and a depth scale, and the 3D scene (viser) embedded.
// One function per thing drawn: the stop bar, the ultrasound frame, the plots, the safety list, the end banner;
// `render` wires them to the telemetry and to one animation-frame loop.

import { get, post, session } from "../api.js";
import { lineChart } from "../charts.js";
import { LATERAL_NOTE, TelemetryClient, Window } from "../live.js";
import { coverageStrip } from "../clinical.js";
import { sceneCard } from "../scene-embed.js";
import { announce, fmt, fmtSig, h, pageTitle, stateBadge } from "../ui.js";

const RENDER_PERIOD_MS = 1000 / 50; // draw at most 50 times a second (telemetry arrives at 50–100 Hz)
const MAX_SAFETY_LINES = 50;
const CANVAS_W = 640, CANVAS_H = 480; // the ultrasound frame is drawn at this size whatever its preview's
const DEPTH_TICK_MM = 10;
const NO_FRAMES_AFTER_SAMPLES = 200; // ~2 s of telemetry without any frame

// -- stop bar ------------------------------------------------------------------------------------------------------

/** The sticky bar: Stop (never navigates away, falls back to the robot stop), state, force, progress, session. */
function stopBar(scan) {
  const stateEl = h("span", { id: "scan-state" }, stateBadge(scan.state));
  const progress = h("progress", { id: "scan-progress", max: 1, value: 0, "aria-label": "Progress along the spine" });
  const progressText = h("span", { id: "progress-text" }, "—");
  const forceNow = h("output", { id: "force-now" }, "—");
  const expiry = h("span", { id: "session-expiry", class: "form-error" });
  const button = h("button", { type: "button", class: "stop", id: "stop-scan" }, "Stop scan");
  const element = h("section", { class: "stopbar", "aria-label": "Scan control" },
    button,
    h("p", { class: "stop-note" }, "Stops the scan in software: the probe lifts off and retracts. ",
      h("strong", {}, "This is not the hardware emergency stop"), " — use the red button on the arm in an emergency."),
    h("div", { class: "stop-status" }, "State: ", stateEl, " · Force: ", forceNow, " · Progress: ", progress, " ", progressText, expiry));

  const stayHere = { redirectOn401: false }; // Stop must work (and say what happened) even with an expired session
  let stopping = false;
  button.addEventListener("click", async () => {
    if (stopping) return;
    stopping = true;
    button.textContent = "Stopping…";
    const who = (session.load() || {}).username || "the live view";
    try {
      await post(`/scans/${scan.id}/stop`, { reason: `stopped from the live view by ${who}` }, stayHere);
      announce("Stop sent: the probe lifts off and retracts.");
    } catch (error) {
      // The scan may have ended a moment ago, or its worker is gone: still tell the robot directly.
      await post(`/robots/${scan.robot_id}/stop`, undefined, stayHere).catch(() => null);
      const expired = error.status === 401 ? " Your session has expired: sign in again, or use the hardware emergency stop." : "";
      announce(`Stop: ${error.message}.${expired}`, "error");
      stopping = false;
      button.textContent = "Stop scan";
    }
  });
  const expiryTimer = setInterval(() => {
    const s = session.load();
    const left = s ? (s.expires_at - Date.now()) / 1000 : 0;
    expiry.textContent = left < 180 ? ` · Session ends in ${Math.max(0, Math.round(left))} s — sign in again in another tab to keep Stop working` : "";
  }, 1000);

  return {
    element,
    setState: (state) => stateEl.replaceChildren(stateBadge(state)),
    ended: () => {
      button.disabled = true;
      button.textContent = "Scan ended";
    },
    /** The newest telemetry sample: force and progress. */
    show(sample) {
      forceNow.textContent = `${fmt(sample.force_n, 2)} N (target ${fmt(sample.target_force_n, 1)} N)`;
      const p = sample.values && sample.values.progress;
      if (Number.isFinite(p)) {
        progress.value = p;
        progressText.textContent = `${fmt(100 * p, 0)} %`;
      } else {
        progress.removeAttribute("value");
        progressText.textContent = "not reported by this job";
      }
    },
    destroy: () => clearInterval(expiryTimer),
  };
}

// -- ultrasound frame ----------------------------------------------------------------------------------------------

/**
 * Where the detection is on the canvas. The job gives `x_px`, `y_px` in the detector's frame (`frame_width_px`
 * wide, 640 for the scan job); without that field they are in the stored image (the protocol's default).
 */
export function detectionOnCanvas(message, d, canvasW = CANVAS_W) {
  const storedW = message.width / (message.scale || 1);
  const frameW = Number.isFinite(d.frame_width_px) && d.frame_width_px > 0 ? d.frame_width_px : storedW;
  const k = canvasW / frameW;
  return { x: (d.x_px + 0.5) * k - 0.5, y: (d.y_px + 0.5) * k - 0.5 };
}

function drawDetection(ctx, message, d) {
  const { x, y } = detectionOnCanvas(message, d);
  ctx.strokeStyle = d.accepted ? "#ffd400" : "#ff7a00";
  ctx.lineWidth = 3;
  ctx.beginPath();
  ctx.arc(x, y, 18, 0, 2 * Math.PI);
  ctx.moveTo(x - 28, y);
  ctx.lineTo(x + 28, y);
  ctx.moveTo(x, y - 28);
  ctx.lineTo(x, y + 28);
  ctx.stroke();
}

/** Depth below the probe face down the left edge, every 10 mm (row 0 of the frame is the skin). */
function drawDepthScale(ctx, message, pixelMm) {
  const storedRows = message.height / (message.scale || 1);
  const mmPerCanvasPx = (pixelMm * storedRows) / CANVAS_H;
  ctx.fillStyle = "rgba(0, 0, 0, 0.55)";
  ctx.fillRect(0, 0, 58, CANVAS_H);
  ctx.strokeStyle = "#ffffff";
  ctx.fillStyle = "#ffffff";
  ctx.lineWidth = 2;
  ctx.font = "15px system-ui, sans-serif";
  ctx.textBaseline = "middle";
  for (let mm = 0; mm <= storedRows * pixelMm + 1e-9; mm += DEPTH_TICK_MM) {
    const y = Math.min(CANVAS_H - 1, mm / mmPerCanvasPx);
    ctx.beginPath();
    ctx.moveTo(44, y);
    ctx.lineTo(58, y);
    ctx.stroke();
    ctx.fillText(`${mm}`, 6, Math.max(9, Math.min(CANVAS_H - 9, y)));
  }
  ctx.fillText("mm", 6, CANVAS_H - 24);
}

function ultrasoundCard(job, strip) {
  const canvas = h("canvas", { id: "us-frame", width: CANVAS_W, height: CANVAS_H, role: "img", "aria-label": "Live ultrasound frame, depth in mm on the left", hidden: true });
  const caption = h("p", { id: "us-caption", class: "help" }, "No ultrasound frame yet.");
  const element = h("section", { "aria-labelledby": "us-h", class: "card" }, h("h2", { id: "us-h" }, "Ultrasound"), h("div", { class: "us-with-strip" }, canvas, strip.el), caption);
  let frames = 0;

  function draw(message) {
    frames += 1;
    const image = new Image();
    image.onload = () => {
      const ctx = canvas.getContext("2d");
      canvas.hidden = false;
      ctx.imageSmoothingEnabled = true;
      ctx.drawImage(image, 0, 0, CANVAS_W, CANVAS_H);
      const d = message.detection;
      if (d && d.present && Number.isFinite(d.x_px) && Number.isFinite(d.y_px)) drawDetection(ctx, message, d);
      if (d && d.pixel_mm > 0) drawDepthScale(ctx, message, d.pixel_mm);
      caption.textContent = d
        ? `t = ${fmt(message.time_s, 1)} s · spinous process ${d.present ? "detected" : "not detected"}, confidence ${fmt(100 * (d.confidence ?? 0), 0)} %` +
          (d.present ? `, offset ${fmt(d.lateral_offset_mm, 1)} mm` : "")
        : `t = ${fmt(message.time_s, 1)} s · no detection for this frame`;
    };
    image.src = `data:${message.media_type || "image/jpeg"};base64,${message.data_b64}`;
  }

  /** Before the first frame: a job that images says when frames come; one that never does says so. */
  function waiting(sample, received) {
    if (frames) return;
    const values = sample.values || {};
    const images = "detection_confidence" in values || "progress" in values || job === "scan";
    if (images) caption.textContent = `No ultrasound frame yet: frames come once the probe is on the back (now: ${sample.state}).`;
    else if (received > NO_FRAMES_AFTER_SAMPLES) caption.textContent = "This job sends no ultrasound frames (e.g. the board experiment).";
  }
  return { element, draw, waiting, get frames() { return frames; } };
}

// -- plots -----------------------------------------------------------------------------------------------------------

function livePlots() {
  const forceBox = h("div", { class: "chart", id: "force-chart" });
  const lateralBox = h("div", { class: "chart", id: "lateral-chart" });
  const noLateral = h("p", { class: "empty", id: "no-lateral" }, "This job reports no lateral offset (e.g. the board experiment).");
  const lateralNote = h("p", { class: "help", id: "lateral-note", hidden: true }, LATERAL_NOTE);
  const forceCard = h("section", { "aria-labelledby": "force-h", class: "card" }, h("h2", { id: "force-h" }, "Contact force"), forceBox);
  const lateralCard = h("section", { "aria-labelledby": "lat-h", class: "card" }, h("h2", { id: "lat-h" }, "Lateral tracking of the spinous process"), lateralBox, lateralNote);
  return { forceBox, lateralBox, noLateral, lateralNote, forceCard, lateralCard };
}

function startPlots(parts) {
  const forcePlot = lineChart(parts.forceBox, {
    title: "Force vs target",
    x: { label: "scan time [s]" },
    yLabel: "force [N]",
    yRange: (u, min, max) => [0, Math.max(max, 1) * 1.25], // from zero: the size of an error is what matters
    series: [{ label: "measured [N]" }, { label: "target [N]", dash: [8, 4], color: "#b3261e" }],
  });
  const lateralPlot = lineChart(parts.lateralBox, {
    title: "Detected offset and the probe's lateral reference",
    x: { label: "scan time [s]" },
    yLabel: "detected, from image centre [mm]",
    y2Label: "reference, across the back [mm]",
    series: [
      { label: "detected [mm]", points: { show: true, size: 4 }, spanGaps: false },
      { label: "reference [mm]", dash: [8, 4], color: "#1b7f3b", scale: "y2" },
    ],
  });
  lateralPlot.root.hidden = true;
  parts.lateralBox.append(parts.noLateral);
  const force = new Window(3);
  const lateral = new Window(3);
  let hasLateral = false;
  return {
    get hasLateral() { return hasLateral; },
    push(batch) {
      for (const m of batch) {
        force.push([m.time_s, m.force_n, m.target_force_n]);
        const v = m.values || {};
        if (v.lateral_offset_mm !== undefined || v.lateral_reference_mm !== undefined) {
          if (!hasLateral) {
            parts.noLateral.remove();
            lateralPlot.root.hidden = false;
            parts.lateralNote.hidden = false;
          }
          hasLateral = true;
          lateral.push([m.time_s, v.lateral_offset_mm, v.lateral_reference_mm]);
        }
      }
      force.trim();
      lateral.trim();
      forcePlot.setData(force.data);
      if (hasLateral) lateralPlot.setData(lateral.data);
    },
    destroy() {
      forcePlot.destroy();
      lateralPlot.destroy();
    },
  };
}

// -- safety events and the end ---------------------------------------------------------------------------------

/** One line per run of the same rule ("×N, last at t"): a rule at its limit can fire every tick. */
function safetyList() {
  const list = h("ul", { id: "safety-events", class: "events" });
  const none = h("p", { id: "no-safety", class: "help" }, "None so far.");
  const element = h("section", { "aria-labelledby": "safety-h" }, h("h2", { id: "safety-h" }, "Safety events"), none, list);
  function text(event) {
    const d = event.data || {};
    if (Number.isFinite(d.value) && Number.isFinite(d.limit)) return `${event.kind}: ${fmtSig(d.value, 4, d.unit || "")} (limit ${fmtSig(d.limit, 4)})`;
    return `${event.kind}: ${event.message}`;
  }
  function add(event) {
    none.remove();
    const last = list.lastElementChild;
    if (last && last.dataset.kind === event.kind) {
      const count = Number(last.dataset.count) + 1;
      last.dataset.count = String(count);
      last.textContent = `${last.dataset.first} s — ${text(event)} (×${count}, last at ${fmt(event.time_s, 2)} s)`;
      return;
    }
    const first = fmt(event.time_s, 2);
    list.append(h("li", { dataset: { kind: event.kind, count: "1", first } }, `${first} s — ${text(event)}`));
    while (list.children.length > MAX_SAFETY_LINES) list.firstElementChild.remove();
  }
  return { element, add };
}

function showEnded(banner, scan, state, reason, live) {
  banner.hidden = false;
  banner.className = `ended ended-${state}`;
  const text = live ? `The scan ended: ${state}${reason ? ` — ${reason}` : ""}. ` : `This scan has ended: ${state}. `;
  banner.replaceChildren(h("p", {}, text, h("a", { href: `/scans/${scan.id}`, id: "view-result" }, "View the result")));
}

// -- the page ------------------------------------------------------------------------------------------------------

export async function render(main, [id]) {
  const scan = await get(`/scans/${id}`);
  const patient = await get(`/patients/${scan.patient_id}`);
  const bar = stopBar(scan);
  const strip = coverageStrip();
  const ultrasound = ultrasoundCard(scan.job, strip);
  const plotParts = livePlots();
  const safety = safetyList();
  const scene = sceneCard({ title: "3D scene: arm, probe, back surface, probe trace and current frame" });
  const ended = h("div", { id: "scan-ended", class: "ended", role: "status", hidden: true });
  const rates = h("span", { id: "live-rates", class: "help" }, "waiting for telemetry…");

  main.append(
    bar.element,
    h("p", { class: "crumbs" }, h("a", { href: `/patients/${patient.id}` }, `${patient.family_name}, ${patient.given_name}`)),
    pageTitle(`Scan #${scan.id} — live`),
    ended,
    h("div", { class: "live-grid" }, plotParts.forceCard, ultrasound.element, plotParts.lateralCard, scene.element),
    safety.element,
    h("p", {}, rates),
  );
  const plots = startPlots(plotParts);
  const metrics = (window.sonospineLive = { received: 0, rendered: 0, renders: [], lastForce: null, lastTime: null, dropped: 0, frames: 0, hasLateral: false, scene: scene.frame.dataset.mode, software: scene.gpu.software });
  // How far the newest drawn sample is behind the newest received one [s of scan time].
  Object.defineProperty(metrics, "lag", { enumerable: true, get: () => (client.stats.lastTimeS ?? 0) - (metrics.lastTime ?? 0) });

  let frameDirty = null;
  const client = new TelemetryClient(scan.id, {
    onState: bar.setState,
    onSafety: safety.add,
    onFrame: (message) => {
      frameDirty = message;
      metrics.frames += 1;
    },
    onEnd: (message) => {
      bar.setState(message.state);
      bar.ended();
      showEnded(ended, scan, message.state, message.reason, true);
    },
  });
  if (scan.state === "done" || scan.state === "aborted") {
    client.close(); // nothing more will come
    bar.ended();
    showEnded(ended, scan, scan.state, scan.abort_reason, false);
  }

  let last = 0;
  let raf = 0;
  function frame(now) {
    raf = requestAnimationFrame(frame);
    if (now - last < RENDER_PERIOD_MS) return;
    last = now;
    const batch = client.drain();
    if (frameDirty) {
      ultrasound.draw(frameDirty);
      frameDirty = null;
    }
    if (!batch.length) return;
    plots.push(batch);
    for (const m of batch) strip.push(m.values || {}); // the coverage of the spine so far
    strip.render();
    const newest = batch[batch.length - 1];
    bar.show(newest);
    ultrasound.waiting(newest, client.stats.received);
    metrics.received = client.stats.received;
    metrics.dropped = client.stats.droppedClient + client.stats.droppedServer;
    metrics.lastForce = newest.force_n;
    metrics.lastTime = newest.time_s;
    metrics.hasLateral = plots.hasLateral;
    metrics.scene = scene.frame.dataset.mode;
    metrics.rendered += 1;
    metrics.renders.push(now);
    if (metrics.renders.length > 120) metrics.renders.shift();
    const span = (client.stats.lastAt - client.stats.firstAt) / 1000;
    const win = metrics.renders.length > 1 ? (metrics.renders.at(-1) - metrics.renders[0]) / 1000 : 0;
    rates.textContent = `telemetry ${span > 0 ? fmt(client.stats.received / span, 0) : "—"} Hz · plots ${win > 0 ? fmt((metrics.renders.length - 1) / win, 0) : "—"} Hz · dropped ${metrics.dropped}`;
  }
  raf = requestAnimationFrame(frame);

  return () => {
    bar.destroy();
    cancelAnimationFrame(raf);
    client.close();
    plots.destroy();
  };
}
