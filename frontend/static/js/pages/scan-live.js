// Live scan view: Stop always in reach, state and progress, force and lateral-offset plots, the live
// ultrasound frame with the detected spinous process, and the 3D scene (viser) embedded.

import { get, post, session } from "../api.js";
import { lineChart } from "../charts.js";
import { TelemetryClient, Window } from "../live.js";
import { announce, fmt, h, pageTitle, stateBadge } from "../ui.js";
import { coverageStrip } from "../clinical.js";

const SCENE_KEY = "sonospine.scene"; // "hidden" keeps the 3D scene closed (e.g. a machine without a GPU)
const RENDER_PERIOD_MS = 1000 / 50;
const MAX_SAFETY_LINES = 50; // draw at most 50 times a second (telemetry arrives at 50–100 Hz)

function sceneSrc() {
  const scheme = location.protocol === "https:" ? "wss:" : "ws:";
  const ws = `${scheme}//${location.host}/scene/ws?token=${session.token}`;
  return `/scene/?websocket=${encodeURIComponent(ws)}`;
}

export async function render(main, [id]) {
  const scan = await get(`/scans/${id}`);
  const patient = await get(`/patients/${scan.patient_id}`);
  const stateEl = h("span", { id: "scan-state" }, stateBadge(scan.state));
  const progress = h("progress", { id: "scan-progress", max: 1, value: 0, "aria-label": "Progress along the spine" });
  const progressText = h("span", { id: "progress-text" }, "—");
  const forceNow = h("output", { id: "force-now" }, "—");
  const stopButton = h("button", { type: "button", class: "stop", id: "stop-scan" }, "Stop scan");
  const ended = h("div", { id: "scan-ended", class: "ended", role: "status", hidden: true });
  const rates = h("span", { id: "live-rates", class: "help" }, "waiting for telemetry…");

  const stopBar = h(
    "section",
    { class: "stopbar", "aria-label": "Scan control" },
    stopButton,
    h("p", { class: "stop-note" }, "Stops the scan in software: the probe lifts off and retracts. ",
      h("strong", {}, "This is not the hardware emergency stop"), " — use the red button on the arm in an emergency."),
    h("div", { class: "stop-status" }, "State: ", stateEl, " · Force: ", forceNow, " · Progress: ", progress, " ", progressText),
  );

  const forceBox = h("div", { class: "chart", id: "force-chart" });
  const lateralBox = h("div", { class: "chart", id: "lateral-chart" });
  const usCanvas = h("canvas", { id: "us-frame", width: 320, height: 240, role: "img", "aria-label": "Live ultrasound frame", hidden: true });
  const usCaption = h("p", { id: "us-caption", class: "help" }, "No ultrasound frame yet.");
  const strip = coverageStrip();
  const sceneHidden = localStorage.getItem(SCENE_KEY) === "hidden";
  const scene = h("iframe", { id: "scene", title: "3D scene: arm, probe, back surface, probe trace and current frame", src: sceneHidden ? null : sceneSrc(), hidden: sceneHidden });
  const sceneToggle = h("button", { type: "button", class: "link", id: "scene-toggle", "aria-controls": "scene" }, sceneHidden ? "Show 3D scene" : "Hide 3D scene");
  sceneToggle.addEventListener("click", () => {
    const hide = !scene.hidden;
    scene.hidden = hide;
    if (hide) scene.removeAttribute("src"); // a hidden scene costs nothing: its connection is closed
    else scene.src = sceneSrc();
    localStorage.setItem(SCENE_KEY, hide ? "hidden" : "shown");
    sceneToggle.textContent = hide ? "Show 3D scene" : "Hide 3D scene";
  });
  const safety = h("ul", { id: "safety-events", class: "events" });
  const noSafety = h("p", { id: "no-safety", class: "help" }, "None so far.");

  main.append(
    stopBar,
    h("p", { class: "crumbs" }, h("a", { href: `/patients/${patient.id}` }, `${patient.family_name}, ${patient.given_name}`)),
    pageTitle(`Scan #${scan.id} — live`),
    ended,
    h("div", { class: "live-grid" },
      h("section", { "aria-labelledby": "force-h", class: "card" }, h("h2", { id: "force-h" }, "Contact force"), forceBox),
      h("section", { "aria-labelledby": "us-h", class: "card" }, h("h2", { id: "us-h" }, "Ultrasound"), h("div", { class: "us-with-strip" }, usCanvas, strip.el), usCaption),
      h("section", { "aria-labelledby": "lat-h", class: "card" }, h("h2", { id: "lat-h" }, "Lateral offset of the spinous process"), lateralBox),
      h("section", { "aria-labelledby": "scene-h", class: "card" }, h("div", { class: "card-head" }, h("h2", { id: "scene-h" }, "3D scene"), sceneToggle), scene),
    ),
    h("section", { "aria-labelledby": "safety-h" }, h("h2", { id: "safety-h" }, "Safety events"), noSafety, safety),
    h("p", {}, rates),
  );

  const forcePlot = lineChart(forceBox, {
    title: "Force vs target",
    x: { label: "scan time [s]" },
    yLabel: "force [N]",
    yRange: (u, min, max) => [0, Math.max(max, 1) * 1.25], // from zero: the size of an error is what matters
    series: [{ label: "measured [N]" }, { label: "target [N]", dash: [8, 4], color: "#b3261e" }],
  });
  const lateralPlot = lineChart(lateralBox, {
    title: "Lateral offset from the image centre",
    x: { label: "scan time [s]" },
    yLabel: "offset [mm]",
    series: [{ label: "detected [mm]", points: { show: true, size: 4 }, spanGaps: false }, { label: "reference [mm]", dash: [8, 4], color: "#1b7f3b" }],
  });
  const force = new Window(3);
  const lateral = new Window(3);
  const metrics = (window.sonospineLive = { received: 0, rendered: 0, renders: [], lastForce: null, lastTime: null, dropped: 0, frames: 0, hasLateral: false });
  // How far the newest drawn sample is behind the newest received one [s of scan time].
  Object.defineProperty(metrics, "lag", { enumerable: true, get: () => (client.stats.lastTimeS ?? 0) - (metrics.lastTime ?? 0) });

  // Stop must never navigate away (not even when the session has expired): it reports what happened instead.
  const stayHere = { redirectOn401: false };
  let stopping = false;
  stopButton.addEventListener("click", async () => {
    if (stopping) return;
    stopping = true;
    stopButton.textContent = "Stopping…";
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
      stopButton.textContent = "Stop scan";
    }
  });
  const expiry = h("span", { id: "session-expiry", class: "form-error" });
  stopBar.querySelector(".stop-status").append(expiry);
  const expiryTimer = setInterval(() => {
    const s = session.load();
    const left = s ? (s.expires_at - Date.now()) / 1000 : 0;
    expiry.textContent = left < 180 ? ` · Session ends in ${Math.max(0, Math.round(left))} s — sign in again in another tab to keep Stop working` : "";
  }, 1000);

  function drawFrame(message) {
    const ctx = usCanvas.getContext("2d");
    const image = new Image();
    image.onload = () => {
      usCanvas.hidden = false;
      if (usCanvas.width !== image.width || usCanvas.height !== image.height) {
        usCanvas.width = image.width;
        usCanvas.height = image.height;
      }
      ctx.drawImage(image, 0, 0);
      const d = message.detection;
      if (d && d.present && Number.isFinite(d.x_px)) {
        const scale = message.scale || 1;
        ctx.strokeStyle = d.accepted ? "#ffd400" : "#ff7a00";
        ctx.lineWidth = 2;
        ctx.beginPath();
        ctx.arc(d.x_px * scale, d.y_px * scale, 10, 0, 2 * Math.PI);
        ctx.moveTo(d.x_px * scale - 16, d.y_px * scale);
        ctx.lineTo(d.x_px * scale + 16, d.y_px * scale);
        ctx.stroke();
      }
      usCaption.textContent = d
        ? `t = ${fmt(message.time_s, 1)} s · spinous process ${d.present ? "detected" : "not detected"}, confidence ${fmt(100 * (d.confidence ?? 0), 0)} %` +
          (d.present ? `, offset ${fmt(d.lateral_offset_mm, 1)} mm` : "")
        : `t = ${fmt(message.time_s, 1)} s · no detection for this frame`;
    };
    image.src = `data:${message.media_type || "image/jpeg"};base64,${message.data_b64}`;
  }

  let frameDirty = null;
  const client = new TelemetryClient(scan.id, {
    onState: (state) => stateEl.replaceChildren(stateBadge(state)),
    onSafety: (event) => {
      noSafety.remove();
      // A rule that keeps firing (e.g. every tick at a limit) is one line with a count, not thousands.
      const lastItem = safety.lastElementChild;
      if (lastItem && lastItem.dataset.kind === event.kind) {
        const count = Number(lastItem.dataset.count) + 1;
        lastItem.dataset.count = String(count);
        lastItem.textContent = `${lastItem.dataset.first} s — ${event.kind}: ${event.message} (×${count}, last at ${fmt(event.time_s, 2)} s)`;
        return;
      }
      const first = fmt(event.time_s, 2);
      safety.append(h("li", { dataset: { kind: event.kind, count: "1", first } }, `${first} s — ${event.kind}: ${event.message}`));
      while (safety.children.length > MAX_SAFETY_LINES) safety.firstElementChild.remove();
    },
    onFrame: (message) => {
      frameDirty = message;
      metrics.frames += 1;
    },
    onEnd: (message) => {
      stateEl.replaceChildren(stateBadge(message.state));
      stopButton.disabled = true;
      stopButton.textContent = "Scan ended";
      ended.hidden = false;
      ended.replaceChildren(
        h("p", {}, `The scan ended: ${message.state}${message.reason ? ` — ${message.reason}` : ""}. `, h("a", { href: `/scans/${scan.id}`, id: "view-result" }, "View the result")),
      );
    },
  });

  if (scan.state === "done" || scan.state === "aborted") {
    client.close(); // nothing more will come
    stopButton.disabled = true;
    stopButton.textContent = "Scan ended";
    ended.hidden = false;
    ended.replaceChildren(h("p", {}, `This scan has ended: ${scan.state}. `, h("a", { href: `/scans/${scan.id}`, id: "view-result" }, "View the result")));
  }

  let last = 0;
  let raf = 0;
  function frame(now) {
    raf = requestAnimationFrame(frame);
    if (now - last < RENDER_PERIOD_MS) return;
    last = now;
    const batch = client.drain();
    if (frameDirty) {
      drawFrame(frameDirty);
      frameDirty = null;
    }
    if (!batch.length) return;
    for (const m of batch) {
      force.push([m.time_s, m.force_n, m.target_force_n]);
      const v = m.values || {};
      strip.push(v);
      if (v.lateral_offset_mm !== undefined || v.lateral_reference_mm !== undefined) {
        if (!metrics.hasLateral) {
          lateralBox.querySelector("#no-lateral")?.remove();
          lateralPlot.root.hidden = false;
        }
        metrics.hasLateral = true;
        lateral.push([m.time_s, v.lateral_offset_mm, v.lateral_reference_mm]);
      }
    }
    const newest = batch[batch.length - 1];
    strip.render();
    force.trim();
    lateral.trim();
    forcePlot.setData(force.data);
    if (metrics.hasLateral) lateralPlot.setData(lateral.data);
    forceNow.textContent = `${fmt(newest.force_n, 2)} N (target ${fmt(newest.target_force_n, 1)} N)`;
    const p = newest.values && newest.values.progress;
    if (Number.isFinite(p)) {
      progress.value = p;
      progressText.textContent = `${fmt(100 * p, 0)} %`;
    } else {
      progress.removeAttribute("value");
      progressText.textContent = "not reported by this job";
    }
    if (!metrics.frames && client.stats.received > 200) usCaption.textContent = "This job sends no ultrasound frames (e.g. the board experiment).";
    metrics.received = client.stats.received;
    metrics.dropped = client.stats.droppedClient + client.stats.droppedServer;
    metrics.lastForce = newest.force_n;
    metrics.lastTime = newest.time_s;
    metrics.rendered += 1;
    metrics.renders.push(now);
    if (metrics.renders.length > 120) metrics.renders.shift();
    const span = (client.stats.lastAt - client.stats.firstAt) / 1000;
    const win = metrics.renders.length > 1 ? (metrics.renders.at(-1) - metrics.renders[0]) / 1000 : 0;
    rates.textContent = `telemetry ${span > 0 ? fmt(client.stats.received / span, 0) : "—"} Hz · plots ${win > 0 ? fmt((metrics.renders.length - 1) / win, 0) : "—"} Hz · dropped ${metrics.dropped}`;
  }
  raf = requestAnimationFrame(frame);
  lateralPlot.root.hidden = true;
  if (!metrics.hasLateral) lateralBox.append(h("p", { class: "empty", id: "no-lateral" }, "This job reports no lateral offset (e.g. the board experiment)."));

  return () => {
    clearInterval(expiryTimer);
    cancelAnimationFrame(raf);
    client.close();
    forcePlot.destroy();
    lateralPlot.destroy();
  };
}
