// Scan result: the coronal image with the measured curves drawn on it, the angles, force and tracking summary,
// safety events, and the downloads for the report (PDF), DICOM and FHIR.

import { ApiError, API, download, get, imageUrl, session } from "../api.js";
import { lineChart } from "../charts.js";
import { LATERAL_NOTE } from "../live.js";
import { coronalViewer } from "../coronal-viewer.js";
import { reviewPanel } from "../review-panel.js";
import { announce, fmt, fmtDateTime, fmtSig, h, pageTitle, stateBadge, stopSummary, table } from "../ui.js";
import { archiveSection, cobbEquivalentText, coverageSection } from "../clinical.js";

const REPORT_SCHEMA = "sonospine.report/1";
const ANNOTATED = "coronal_annotated.png"; // the measurement's own drawing of the curves, when the job writes it
const SVG = "http://www.w3.org/2000/svg";

function svg(tag, attrs = {}, text = null) {
  const el = document.createElementNS(SVG, tag);
  for (const [k, v] of Object.entries(attrs)) el.setAttribute(k, String(v));
  if (text !== null) el.textContent = text;
  return el;
}

/** Row of the coronal PNG at patient height y [mm]: from report.coronal (cranial at the top of the image). */
export function rowOf(coronal, rows, yMm) {
  const d = coronal.display;
  if (d && Number.isFinite(d.top_y_mm) && d.mm_per_px > 0) return (d.top_y_mm - yMm) / d.mm_per_px;
  const grid = coronal.projection || coronal;
  const [, y0] = grid.origin_mm;
  return rows - 1 - (yMm - y0) / grid.pixel_spacing_mm;
}

function overlayCurves(figure, img, report, stage) {
  const c = report.coronal || {};
  const grid = c.projection || c;
  const rows = img.naturalHeight, cols = img.naturalWidth;
  const gridMatches = Array.isArray(grid.shape_yx) && grid.shape_yx[0] === rows && grid.shape_yx[1] === cols;
  if (!(c.display || (gridMatches && Array.isArray(grid.origin_mm) && grid.pixel_spacing_mm > 0))) {
    figure.append(h("p", { class: "help" }, "The curves are listed below; this image carries no mapping to draw them on."));
    return;
  }
  const layer = svg("svg", { viewBox: `0 0 ${cols} ${rows}`, width: cols, height: rows, class: "overlay", "aria-hidden": "true" });
  report.curves.forEach((curve, i) => {
    const top = rowOf(c, rows, curve.upper_mm), bottom = rowOf(c, rows, curve.lower_mm);
    const color = ["#ffd400", "#00e0ff", "#ff6bd6"][i % 3];
    for (const y of [top, bottom]) layer.append(svg("line", { x1: 0, x2: cols, y1: y, y2: y, stroke: color, "stroke-width": 2, "stroke-dasharray": "8 5" }));
    const x = curve.convex === "right" ? cols - 14 : 14;
    layer.append(svg("line", { x1: x, x2: x, y1: top, y2: bottom, stroke: color, "stroke-width": 3 }));
    const label = `${levelText(curve)} · Cobb ${fmt(curve.cobb_estimate_deg, 1)}° · SPA ${fmt(curve.spa_deg, 1)}°`;
    layer.append(svg("text", { x: cols / 2, y: Math.min(top, bottom) - 6, fill: color, "font-size": Math.max(12, rows / 40), "text-anchor": "middle", "paint-order": "stroke", stroke: "#000", "stroke-width": 3 }, label));
  });
  stage.append(layer);
  return layer;
}

/** "28.7 °", with its interval when the report states one: "28.7 ° (25.1–32.0 °)". */
export function angleText(value, interval) {
  const text = fmt(value, 1, "°");
  if (!Array.isArray(interval) || interval.length !== 2 || !interval.every(Number.isFinite)) return text;
  return `${text} (${fmt(interval[0], 1)}–${fmt(interval[1], 1, "°")})`;
}

/** A safety event's line: from its numbers when it carries them ("0.01514 m/s (limit 0.015)"), else its text. */
export function safetyText(kind, message, data) {
  const d = data || {};
  if (Number.isFinite(d.value) && Number.isFinite(d.limit)) {
    const rule = message.split(":")[0];
    return `${kind}: ${rule}: ${fmtSig(d.value, 4, d.unit || "")} (limit ${fmtSig(d.limit, 4)})`;
  }
  return `${kind}: ${message}`;
}

/** telemetry.csv → columns by name (numbers; empty cells are null). */
export function parseTelemetry(text) {
  const lines = text.trim().split("\n");
  const names = lines[0].split(",");
  const columns = Object.fromEntries(names.map((n) => [n, []]));
  const step = Math.max(1, Math.floor((lines.length - 1) / 4000)); // at most ~4000 points a series
  for (let i = 1; i < lines.length; i += step) {
    const cells = lines[i].split(",");
    names.forEach((n, j) => {
      const v = cells[j];
      const number = v === "" || v === undefined ? NaN : Number(v);
      columns[n].push(n === "state" ? v : Number.isFinite(number) ? number : null);
    });
  }
  return columns;
}

async function telemetryPlots(scan, section) {
  const response = await fetch(`${API}/scans/${scan.id}/artifacts/telemetry.csv`, { headers: { Authorization: `Bearer ${session.token}` } });
  if (!response.ok) return [];
  const t = parseTelemetry(await response.text());
  const forceBox = h("div", { class: "chart", id: "result-force-chart" });
  const lateralBox = h("div", { class: "chart", id: "result-lateral-chart" });
  section.append(
    h("p", { class: "help" }, "Drag across a plot to zoom into a stretch of the scan; double-click to zoom out. The legend follows the cursor."),
    forceBox);
  const plots = [];
  const force = lineChart(forceBox, {
    title: "Contact force during the scan",
    x: { label: "scan time [s]" },
    yLabel: "force [N]",
    yRange: (_u, _min, max) => [0, Math.max(max ?? 1, 1) * 1.25], // from zero: the size of an error is what matters
    series: [{ label: "measured [N]" }, { label: "target [N]", dash: [8, 4], color: "#b3261e" }],
    zoom: true,
    live: true,
  });
  force.setData([t.time_s, t.force_n, t.target_force_n]);
  plots.push(force);
  if (t.lateral_offset_mm || t.lateral_reference_mm) {
    section.append(lateralBox, h("p", { class: "help", id: "result-lateral-note" }, LATERAL_NOTE));
    const lateral = lineChart(lateralBox, {
      title: "Lateral tracking",
      x: { label: "scan time [s]" },
      yLabel: "detected offset from the image centre [mm]",
      y2Label: "probe target across the back [mm]",
      series: [
        { label: "detected [mm]", points: { show: true, size: 3 } },
        { label: "reference [mm]", dash: [8, 4], color: "#1b7f3b", scale: "y2" },
      ],
      zoom: true,
      live: true,
    });
    lateral.setData([t.time_s, t.lateral_offset_mm || t.time_s.map(() => null), t.lateral_reference_mm || t.time_s.map(() => null)]);
    plots.push(lateral);
  }
  return plots;
}



function levelText(curve) {
  if (Array.isArray(curve.levels) && curve.levels.length) return curve.levels.join("–");
  if (typeof curve.levels === "string" && curve.levels) return curve.levels;
  return `${fmt(curve.upper_mm, 0)}–${fmt(curve.lower_mm, 0)} mm`;
}

function summaryRows(report) {
  const rows = [];
  const f = report.force || {};
  const t = report.tracking || {};
  if (f.target_n !== undefined) rows.push(["Target force", fmt(f.target_n, 1, "N")]);
  if (f.rms_error_n !== undefined) rows.push(["Force error (RMS, sweep)", fmt(f.rms_error_n, 2, "N")]);
  if (f.max_abs_error_n !== undefined) rows.push(["Force error (max, sweep)", fmt(f.max_abs_error_n, 2, "N")]);
  if (t.lateral_rms_mm !== undefined) rows.push(["Lateral tracking (RMS)", fmt(t.lateral_rms_mm, 2, "mm")]);
  if (report.frames !== undefined) rows.push(["Ultrasound frames", String(report.frames)]);
  if (report.durations && report.durations.sweep_s !== undefined) rows.push(["Sweep duration", fmt(report.durations.sweep_s, 1, "s")]);
  return rows;
}

function boardRows(report) {
  return Object.entries(report)
    .filter(([, v]) => typeof v === "number" || typeof v === "boolean")
    .slice(0, 16)
    .map(([k, v]) => [k.replaceAll("_", " "), typeof v === "number" ? String(Math.abs(v) < 1e-3 && v !== 0 ? v.toExponential(2) : +v.toFixed(4)) : String(v)]);
}

/**
 * What a stopped scan's result rests on (report.completeness, controller.scan.completeness): the banner of a
 * partial result (share of the planned sweep, the levels it reached, why it stopped), or why none could be made.
 * A scan job that left no report at all (its worker was killed) says so with the scan's abort reason.
 */
export function completenessBanner(scan, report) {
  const c = report && report.completeness;
  if (c && c.status === "partial") {
    const levels = (c.levels_swept || []).length
      ? `; levels reached ${c.levels_swept[0]}–${c.levels_swept[c.levels_swept.length - 1]} of ${(c.levels_planned || []).join(", ") || "the region"} (estimated from the marks)`
      : "";
    return h("section", { class: "banner warning", id: "partial-result", role: "status" },
      h("strong", {}, "PARTIAL RESULT"),
      ` — measured on ${fmt(100 * c.share, 0)} % of the planned sweep (${fmt(c.swept_mm, 0)} of ${fmt(c.planned_mm, 0, "mm")})${levels}. `,
      `${c.reason || ""}. The angles and the coverage below describe the swept stretch only; a curve beyond it is not measured.`);
  }
  if (c && c.status === "none") {
    return h("section", { class: "banner warning", id: "no-result", role: "status" },
      h("strong", {}, "No result could be made"), ` — ${c.reason || "no reason recorded"}. The recorded files are kept below.`);
  }
  if (!report && scan.job === "scan" && (scan.state === "aborted" || scan.state === "done")) {
    return h("section", { class: "banner warning", id: "no-result", role: "status" },
      h("strong", {}, "No result could be made"),
      ` — the scan ended without a report (${scan.abort_reason || "no reason recorded"}). What it recorded is kept below (Recorded files).`);
  }
  return null;
}

function factList(rows, id) {
  return h("dl", { class: "facts", id }, rows.map(([k, v]) => [h("dt", {}, k), h("dd", {}, v)]));
}

export async function render(main, [id]) {
  const scan = await get(`/scans/${id}`);
  const patient = await get(`/patients/${scan.patient_id}`);
  const report = scan.report;
  const completeness = report && report.completeness;
  // a scan report whose imaging made nothing is not a measurement (no image, no angles): it says why instead
  const measured = report && report.schema === REPORT_SCHEMA && !(completeness && completeness.status === "none");
  const urls = [];

  main.append(
    h("p", { class: "crumbs" }, h("a", { href: `/patients/${patient.id}` }, `${patient.family_name}, ${patient.given_name}`)),
    pageTitle(`Scan #${scan.id} — result`),
    h("dl", { class: "facts card" },
      h("dt", {}, "State"), h("dd", { id: "result-state" }, stateBadge(scan.state), scan.abort_reason ? ` — ${scan.abort_reason}` : ""),
      h("dt", {}, "Patient"), h("dd", {}, `${patient.family_name}, ${patient.given_name} (MRN ${patient.mrn})`),
      h("dt", {}, "Started"), h("dd", {}, fmtDateTime(scan.started_at)),
      h("dt", {}, "Ended"), h("dd", {}, fmtDateTime(scan.ended_at)),
      h("dt", {}, "Force"), h("dd", {}, `${fmt(scan.target_force_n, 1, "N")} (${scan.force_source})`),
      h("dt", {}, "Job"), h("dd", {}, scan.job)),
  );
  if (scan.state === "aborted") {
    main.append(h("div", { class: "banner warning", id: "aborted-banner", role: "status" },
      h("strong", {}, "Scan aborted"), ` — ${scan.abort_reason || "no reason recorded"}. `,
      measured ? "What was recorded up to the stop is shown below; a partial sweep may miss or cut short a curve." : "Nothing was measured."));
  }
  const banner = completenessBanner(scan, report);
  if (banner) main.append(banner);
  if (scan.state === "done" || scan.state === "aborted") main.append(await reviewPanel(scan.id));
  if (scan.state === "aborted" && scan.started_at) {
    // An aborted scan latched its robot's stop; say so while the stop is still this scan's and unacknowledged.
    const robot = await get(`/robots/${scan.robot_id}`).catch(() => null);
    const latch = robot && robot.stop_latched;
    const robotsLink = h("a", { href: "/robots" }, "Robots page");
    const text = !robot
      ? ["After an aborted scan the robot stays stopped until a person acknowledges the stop on the ", robotsLink, "."]
      : !latch
        ? ["The robot was stopped after this scan; the stop has since been acknowledged (", robotsLink, ")."]
        : latch.scan_id === scan.id
          ? ["After this aborted scan the robot stays stopped until a person acknowledges the stop. Check the robot and the patient, then acknowledge it on the ", robotsLink, "."]
          : [`${stopSummary(latch)}. It stays stopped until a person acknowledges the stop on the `, robotsLink, "."];
    main.append(
      h("section", { class: `card${latch ? " stop-notice" : ""}`, id: "robot-stop", "aria-labelledby": "robot-stop-h" },
        h("h2", { id: "robot-stop-h" }, latch ? `Robot ${robot.name} stays stopped` : "Robot stop"),
        h("p", {}, text)),
    );
  }
  if (scan.state === "running" || scan.state === "stopping" || scan.state === "queued") {
    main.append(h("p", {}, "This scan has not ended yet. ", h("a", { href: `/scans/${scan.id}/live` }, "Open the live view")));
  }

  const figure = h("figure", { class: "coronal card", id: "coronal" });
  if (measured) {
    const names = new Set(scan.artifacts.map((a) => a.name));
    const orientation = (report.coronal && report.coronal.orientation) || "cranial at the top";
    if (names.has(ANNOTATED) || names.has("coronal.png")) {
      // The measurement's own drawing of the curves (end levels, SPA line, Cobb lines) when it made one, else the
      // page draws the end levels on the plain image; "Curves" switches between them.
      const annotatedStored = names.has(ANNOTATED);
      const img = h("img", { alt: `Coronal ultrasound image of scan ${scan.id} with the measured curves drawn on it`, id: "coronal-image", dataset: { annotated: String(annotatedStored) } });
      const [annotated, plain] = await Promise.all([
        annotatedStored ? imageUrl(`/scans/${scan.id}/artifacts/${ANNOTATED}`) : Promise.resolve(null),
        names.has("coronal.png") ? imageUrl(`/scans/${scan.id}/coronal.png`) : Promise.resolve(null),
      ]);
      urls.push(...[annotated, plain].filter(Boolean));
      let layer = null;
      const viewer = coronalViewer({
        img,
        curvesShown: true,
        onCurves: (show) => {
          if (annotatedStored && plain) {
            img.src = show ? annotated : plain;
            img.dataset.annotated = String(show);
          }
          if (layer) layer.toggleAttribute("hidden", !show); // an SVG element has no .hidden property
        },
      });
      if (!annotatedStored) img.addEventListener("load", () => { layer = overlayCurves(figure, img, report, viewer.stage); }, { once: true });
      img.src = annotated || plain;
      figure.append(viewer.element, h("figcaption", {}, `Coronal projection (${orientation})${annotatedStored ? ", with the curves as measured" : ". Dashed lines: end levels of each curve"}.`));
    } else {
      figure.append(h("p", {}, "No coronal image was stored for this scan."));
    }
    main.append(
      h("section", { "aria-labelledby": "angles-h" },
        h("h2", { id: "angles-h" }, "Measured angles"),
        h("p", { id: "max-cobb", class: "big-number" }, `Largest Cobb estimate: ${fmt(report.max_cobb_estimate_deg, 1, "°")}`),
        table("Curves, top to bottom", [
          { label: "Curve", cell: (c) => levelText(c) },
          { label: "Convex", cell: (c) => c.convex },
          { label: "SPA", cell: (c) => fmt(c.spa_deg, 1, "°") },
          { label: "Cobb estimate", cell: (c) => fmt(c.cobb_estimate_deg, 1, "°") },
          ...((report.curves || []).some((c) => c.cobb_equivalent)
            ? [{ label: "Cobb-equivalent (95 % interval), category", cell: (c) => cobbEquivalentText(c) }]
            : []),
        ], report.curves || [], "No curve was found (a straight spine).")),
      figure,
      coverageSection(report) || "",
      h("section", { "aria-labelledby": "summary-h", id: "force-tracking" }, h("h2", { id: "summary-h" }, "Force and tracking"), factList(summaryRows(report), "summary")),
    );
  } else if (report && report.schema === REPORT_SCHEMA) {
    // a scan that made no result: its banner says why; the sweep's own figures still stand
    main.append(h("section", { "aria-labelledby": "summary-h", id: "force-tracking" }, h("h2", { id: "summary-h" }, "Force and tracking"), factList(summaryRows(report), "summary")));
  } else if (report) {
    main.append(
      h("section", { "aria-labelledby": "summary-h" },
        h("h2", { id: "summary-h" }, "Summary"),
        h("p", { id: "no-curvature" }, `This scan ran the “${scan.job}” job, which measures no curvature: there is no coronal image and no angles. Its own metrics:`),
        factList(boardRows(report), "summary")),
    );
  } else if ((scan.state === "done" || scan.state === "aborted") && scan.job !== "scan") {
    main.append(h("p", { id: "no-curvature" }, "The scan ended without a report."));
  }

  // Consecutive events of one rule are one line with a count (a rule at its limit can fire every tick).
  const safety = [];
  for (const e of scan.events.filter((x) => x.kind === "safety" || x.kind === "error")) {
    const rule = (e.data && e.data.kind) || e.message.split(":")[0];
    const last = safety[safety.length - 1];
    if (last && last.rule === rule) {
      last.count += 1;
      last.lastAt = e.at;
    } else {
      safety.push({ rule, count: 1, at: e.at, lastAt: e.at, text: safetyText(e.kind, e.message, e.data) });
    }
  }
  const safetyLines = safety.map((x) => `${fmtDateTime(x.at)} — ${x.text}` + (x.count > 1 ? ` (×${x.count}, until ${fmtDateTime(x.lastAt)})` : ""));
  main.append(
    h("section", { "aria-labelledby": "safety-h" },
      h("h2", { id: "safety-h" }, "Safety events"),
      safetyLines.length ? h("ul", { class: "events", id: "safety-list" }, safetyLines.map((s) => h("li", {}, s))) : h("p", { id: "safety-list" }, "None.")),
  );

  const ended = scan.state === "done" || scan.state === "aborted";
  const exports = [
    ["PDF report", `/scans/${scan.id}/export/pdf`, `scan-${scan.id}.pdf`, ended],
    ["DICOM image", `/scans/${scan.id}/export/dicom`, `scan-${scan.id}.dcm`, measured],
    ["DICOM SR (angles)", `/scans/${scan.id}/export/dicom-sr`, `scan-${scan.id}-sr.dcm`, measured],
    ["FHIR DiagnosticReport", `/fhir/DiagnosticReport/${scan.id}`, `scan-${scan.id}.fhir.json`, measured],
  ];
  main.append(
    h("section", { "aria-labelledby": "dl-h" },
      h("h2", { id: "dl-h" }, "Downloads"),
      h("div", { class: "actions", id: "downloads" },
        exports.map(([label, path, name, ok]) =>
          h("button", {
            type: "button",
            disabled: !ok,
            title: ok ? null : measured ? "available once the scan has ended" : "needs a measured scan (sonospine.report/1)",
            onclick: () => download(path, name).then(() => announce(`${label} downloaded`)).catch((e) => announce(e instanceof ApiError ? e.message : String(e), "error")),
          }, label))),
      measured ? null : h("p", { class: "help" }, "DICOM and FHIR exports need a measured scan."),
      completeness && completeness.status === "partial" ? h("p", { class: "help", id: "partial-exports" }, "The exports say the result is partial: DICOM SR Completion Flag PARTIAL, FHIR status partial, a statement on the PDF.") : null,
      h("h3", {}, "Recorded files"),
      table("Artifacts", [
        { label: "File", cell: (a) => h("button", { type: "button", class: "link", onclick: () => download(`/scans/${scan.id}/artifacts/${a.name}`, a.name).catch((e) => announce(e.message, "error")) }, a.name) },
        { label: "Size", cell: (a) => `${fmt(a.size_bytes / 1024, 1)} KiB` },
        { label: "Complete", cell: (a) => (a.complete ? "yes" : "no (recorded up to a stop)") },
      ], scan.artifacts, "No files.")),
  );
  const plots = [];
  const tracking = main.querySelector("#force-tracking") || main.querySelector("section[aria-labelledby=summary-h]");
  if (tracking && scan.artifacts.some((a) => a.name === "telemetry.csv")) plots.push(...(await telemetryPlots(scan, tracking)));
  const archive = measured ? archiveSection(scan) : null;
  if (archive) main.append(archive.el);
  return () => {
    urls.forEach((u) => URL.revokeObjectURL(u));
    plots.forEach((p) => p.destroy());
    archive?.stop();
  };
}
