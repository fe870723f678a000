// Clinical additions shared by the scan pages: the Cobb-equivalent with its interval, the coverage strip (live)
// and map (result), the archive exports, the worklist picker (new scan) and the progression view (patient).
// Self-contained: each page imports what it shows and gives it a container.

import { ApiError, get, imageUrl, post } from "./api.js";
import { navigate } from "./main.js";
import { announce, fmt, fmtDateTime, h, table } from "./ui.js";

const MIN_CONFIDENCE = 0.5; // the report's coverage rule (models.curvature.coverage)

/** "31.2° (95 %: 27.0–35.4°), moderate" — the curve on the Cobb scale with its interval and category. */
export function cobbEquivalentText(curve) {
  const eq = curve && curve.cobb_equivalent;
  if (!eq) return "—";
  const [low, high] = eq.ci95_deg;
  const reach = eq.categories_in_interval && eq.categories_in_interval.length > 1 ? ` (interval reaches ${eq.categories_in_interval.join(", ")})` : "";
  return `${fmt(eq.deg, 1, "°")} (95 %: ${fmt(low, 1)}–${fmt(high, 1, "°")}), ${eq.category}${reach}`;
}

/** The live strip: which part of the sweep (bottom: waist, top: neck) has good detections so far. */
export function coverageStrip(bins = 60) {
  const canvas = h("canvas", { id: "coverage-strip", width: 18, height: 240, role: "img", "aria-label": "Coverage of the spine so far (bottom: waist, top: neck)", title: "green: imaged with good detections; amber: imaged, few detections; grey: not yet" });
  const frames = new Uint32Array(bins), good = new Uint32Array(bins);
  const ctx = canvas.getContext("2d");
  function draw() {
    const hBin = canvas.height / bins;
    for (let i = 0; i < bins; i++) {
      ctx.fillStyle = !frames[i] ? "#d9d9d9" : good[i] >= 0.5 * frames[i] ? "#1b7f3b" : "#e0a100";
      ctx.fillRect(0, canvas.height - (i + 1) * hBin, canvas.width, Math.ceil(hBin));
    }
  }
  draw();
  let dirty = false;
  return {
    el: h("figure", { class: "coverage-strip" }, canvas, h("figcaption", { class: "help" }, "Coverage")),
    /** One telemetry sample's values: progress (0–1 along the sweep) and detection confidence. */
    push(values) {
      const p = values && values.progress, c = values && values.detection_confidence;
      if (!Number.isFinite(p) || p <= 0 || p > 1) return;
      const i = Math.min(bins - 1, Math.floor(p * bins));
      frames[i] += 1;
      if (Number.isFinite(c) && c >= MIN_CONFIDENCE) good[i] += 1;
      dirty = true;
    },
    render() {
      if (dirty) draw();
      dirty = false;
    },
    get covered() {
      return Array.from(frames).filter((n, i) => n && good[i] >= 0.5 * n).length / bins;
    },
  };
}

/** The result's coverage: share imaged with good detections, per level, and a warning for every gap. */
export function coverageSection(report) {
  const cov = report && report.coverage;
  if (!cov) return null;
  const gaps = cov.gaps || [];
  const missing = cov.missing_levels || [];
  const warn = gaps.length || missing.length;
  const gapText = (g) => `${fmt(g.from_mm, 0)}–${fmt(g.to_mm, 0)} mm${g.levels && g.levels.length ? ` (${g.levels.join(", ")})` : ""}`;
  return h("section", { "aria-labelledby": "coverage-h", id: "coverage" },
    h("h2", { id: "coverage-h" }, "Coverage"),
    warn ? h("p", { class: "form-error", id: "coverage-warning", role: "alert" },
      gaps.length ? `Gaps without good detections: ${gaps.map(gapText).join("; ")}. ` : "",
      missing.length ? `Levels not imaged: ${missing.join(", ")}. ` : "",
      "Angles across a gap rest on fewer vertebrae; consider scanning that stretch again.") : h("p", { id: "coverage-ok" }, "The whole spine was imaged with good detections."),
    h("p", { class: "help" }, `${fmt(100 * cov.share, 0)} % of the sweep covered; ${cov.rule || ""}`),
    Object.keys(cov.per_level || {}).length ? h("p", { class: "coverage-levels", id: "coverage-levels" },
      Object.entries(cov.per_level).map(([level, share]) => h("span", { class: share >= 0.8 ? "level ok" : "level short", title: `${fmt(100 * share, 0)} % covered` }, level))) : null);
}

/** The archive: send the scan, see each export's state, the archive's answer, and retry a failed one. */
export function archiveSection(scan) {
  const list = h("div", { id: "archive-exports" });
  const send = h("button", { type: "button", id: "archive-send", disabled: scan.state !== "done" }, "Send to archive");
  let timer = null;
  async function refresh() {
    clearTimeout(timer);
    let jobs;
    try {
      jobs = await get(`/scans/${scan.id}/exports`);
    } catch (error) {
      list.replaceChildren(h("p", { class: "form-error" }, error.message));
      return;
    }
    list.replaceChildren(table("Archive exports", [
      { label: "Export", cell: (j) => `#${j.id}` },
      { label: "State", cell: (j) => h("span", { class: `badge state-${j.state}`, "data-state": j.state }, j.state) },
      { label: "Attempts", cell: (j) => String(j.attempts) },
      { label: "Stored", cell: (j) => (j.stored.length ? j.stored.map((s) => s.kind).join(", ") : "—") },
      { label: "Archive's answer", cell: (j) => (j.last_error ? h("span", { class: "form-error" }, j.last_error) : j.sent_at ? `stored ${fmtDateTime(j.sent_at)}` : j.next_attempt_at ? `next try ${fmtDateTime(j.next_attempt_at)}` : "—") },
      { label: "", cell: (j) => (j.state === "failed" || j.state === "pending" ? h("button", { type: "button", class: "link archive-retry", onclick: () => post(`/exports/${j.id}/retry`).then(refresh).catch((e) => announce(e.message, "error")) }, "Retry now") : "") },
    ], jobs, "Not sent to the archive yet."));
    if (jobs.some((j) => j.state === "pending" || j.state === "sending")) timer = setTimeout(refresh, 1500);
  }
  send.addEventListener("click", async () => {
    try {
      await post(`/scans/${scan.id}/export/archive`);
      announce("Sending to the archive…");
    } catch (error) {
      announce(error instanceof ApiError ? error.message : String(error), "error");
    }
    refresh();
  });
  refresh();
  return {
    el: h("section", { "aria-labelledby": "archive-h", id: "archive" }, h("h2", { id: "archive-h" }, "Hospital archive (PACS)"),
      h("p", { class: "help" }, "The coronal image, the sweep and the measurements (DICOM SR) go to the archive; a failed export is retried in the background."),
      h("div", { class: "actions" }, send), list),
    stop: () => clearTimeout(timer),
  };
}

/** Today's scheduled exams from the archive's worklist; choosing one opens the new-scan page with its patient and order. */
export function worklistPicker() {
  const body = h("div", { id: "worklist" });
  const load = h("button", { type: "button", id: "worklist-load" }, "Load today's worklist");
  load.addEventListener("click", async () => {
    body.replaceChildren(h("p", { class: "help" }, "Asking the archive…"));
    let entries;
    try {
      entries = await get("/modality-worklist");
    } catch (error) {
      body.replaceChildren(h("p", { class: "form-error", id: "worklist-error", role: "alert" }, error.message));
      return;
    }
    body.replaceChildren(table("Scheduled exams", [
      { label: "Time", cell: (e) => e.scheduled_start.slice(8, 10) ? `${e.scheduled_start.slice(8, 10)}:${e.scheduled_start.slice(10, 12)}` : e.scheduled_start },
      { label: "Patient", cell: (e) => `${e.patient_name.replaceAll("^", ", ")} (${e.patient_id || "no ID"})` },
      { label: "Accession", cell: (e) => e.accession_number },
      { label: "Procedure", cell: (e) => e.requested_procedure },
      { label: "", cell: (e) => h("button", { type: "button", class: "worklist-use", "data-accession": e.accession_number, onclick: () => use(e) }, "Scan this patient") },
    ], entries, "No exams scheduled today for this modality."));
  });
  async function use(entry) {
    try {
      const order = await post("/modality-worklist/patient", { entry });
      const q = new URLSearchParams({ patient: order.patient_id, accession: order.accession_number, study: order.study_instance_uid, procedure: order.requested_procedure_id });
      navigate(`/scans/new?${q}`);
    } catch (error) {
      body.prepend(h("p", { class: "form-error", id: "worklist-error", role: "alert" }, error.message));
    }
  }
  return h("section", { "aria-labelledby": "worklist-h", class: "card" }, h("h2", { id: "worklist-h" }, "From the worklist"), load, body);
}

/** The order (accession number, study, requested procedure) the new-scan page was opened with, for the scan body. */
export function orderFromParams(params) {
  const order = {};
  if (params.accession) order.accession_number = params.accession;
  if (params.study) order.study_instance_uid = params.study;
  if (params.procedure) order.requested_procedure_id = params.procedure;
  return order;
}

/** Side by side: this scan and the previous one, images aligned on the same level, each curve's change against the
 * measurements' own variability (the change is real when it exceeds 1.96·√(σ₁² + σ₂²), σ from each 95 % interval). */
export async function progressionSection(measured) {
  if (measured.length < 2) return null;
  const [prev, cur] = measured.slice(-2);
  const sigma = (c) => (c && c.cobb_equivalent ? (c.cobb_equivalent.ci95_deg[1] - c.cobb_equivalent.ci95_deg[0]) / (2 * 1.96) : null);
  const key = (c) => (c.levels && c.levels.length ? c.levels.join("–") : null);
  const before = Object.fromEntries(prev.report.curves.filter(key).map((c) => [key(c), c]));
  const rows = cur.report.curves.map((c) => {
    const p = before[key(c)] || prev.report.curves.find((x) => x.convex === c.convex && Math.abs(x.upper_mm - c.upper_mm) < 40);
    const now = c.cobb_equivalent ? c.cobb_equivalent.deg : c.cobb_estimate_deg;
    const then = p ? (p.cobb_equivalent ? p.cobb_equivalent.deg : p.cobb_estimate_deg) : null;
    const s1 = sigma(c), s2 = sigma(p);
    const limit = s1 !== null && s2 !== null ? 1.96 * Math.hypot(s1, s2) : null;
    const change = then === null ? null : now - then;
    return { curve: key(c) || `${fmt(c.upper_mm, 0)}–${fmt(c.lower_mm, 0)} mm`, then, now, change, limit };
  });
  const images = await Promise.all([prev, cur].map((s) => imageUrl(`/scans/${s.id}/coronal.png`).catch(() => null)));
  const imgs = images.map((url, i) => (url ? h("img", { src: url, alt: `Coronal image of scan ${[prev, cur][i].id}` }) : null));
  const figures = [prev, cur].map((s, i) => h("figure", { class: "progression-image", "data-scan": s.id },
    imgs[i] || h("p", {}, "No image."),
    h("figcaption", {}, `Scan #${s.id}, ${fmtDateTime(s.started_at || s.created_at)}`)));
  if (imgs.every(Boolean)) Promise.all(imgs.map((im) => im.decode().catch(() => null))).then(() => alignOnLevels(figures, imgs, [prev, cur]));
  return h("section", { "aria-labelledby": "progression-h", id: "progression" },
    h("h2", { id: "progression-h" }, "Progression: this scan against the previous one"),
    h("div", { class: "progression-grid" }, figures),
    table("Change per curve", [
      { label: "Curve", cell: (r) => r.curve },
      { label: `Scan #${prev.id}`, cell: (r) => fmt(r.then, 1, "°") },
      { label: `Scan #${cur.id}`, cell: (r) => fmt(r.now, 1, "°") },
      { label: "Change", cell: (r) => (r.change === null ? "new curve" : `${r.change >= 0 ? "+" : ""}${fmt(r.change, 1, "°")}`) },
      { label: "Beyond measurement variability?", cell: (r) => (r.change === null || r.limit === null ? "—" : Math.abs(r.change) > r.limit ? h("strong", { class: "progressed" }, `yes (> ±${fmt(r.limit, 1, "°")})`) : `no (within ±${fmt(r.limit, 1, "°")})`) },
    ], rows, "No curves to compare."),
    h("p", { class: "help" }, "Each angle is the Cobb-equivalent; a change counts when it exceeds 1.96·√(σ₁² + σ₂²), σ of each scan from its 95 % interval. Images are shifted so the same level sits at the same height."));
}

/** The y [mm] both scans name: the end vertebra of a curve that both report under the same level, else the first
 * curve's upper end of each. */
function sharedLevelY(prev, cur) {
  const ends = (s) => Object.fromEntries(s.report.curves.flatMap((c) => (c.levels ? [[c.levels[0], c.upper_mm], [c.levels[1], c.lower_mm]] : [])));
  const a = ends(prev), b = ends(cur);
  const level = Object.keys(b).find((name) => name in a);
  if (level) return [a[level], b[level], level];
  const first = (s) => (s.report.curves[0] ? s.report.curves[0].upper_mm : null);
  return [first(prev), first(cur), null];
}

/** Shift one image down so that the shared level sits at the same height in both (coronal.png: the report's grid). */
function alignOnLevels(figures, imgs, scans) {
  const [ya, yb, level] = sharedLevelY(...scans);
  if (ya === null || yb === null) return;
  const rows = imgs.map((im, i) => rowOfPng(scans[i].report.coronal, im.naturalHeight, [ya, yb][i]));
  if (rows.some((r) => r === null)) return;
  const px = rows.map((r, i) => (r * imgs[i].clientHeight) / imgs[i].naturalHeight);
  const shift = px[0] - px[1];
  figures[shift > 0 ? 1 : 0].style.marginTop = `${Math.abs(shift)}px`;
  figures.forEach((f) => (f.dataset.alignedOn = level || "first curve"));
}

function rowOfPng(coronal, rows, yMm) {
  const grid = coronal && (coronal.projection || coronal);
  if (!grid || !Array.isArray(grid.origin_mm) || !(grid.pixel_spacing_mm > 0)) return null;
  return rows - 1 - (yMm - grid.origin_mm[1]) / grid.pixel_spacing_mm;
}
