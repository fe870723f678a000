// Patient page: demographics (editable; each change audited with its old and new value), the record's history,
// previous scans with their angles and review, and the trend of the angles over time.

import { get, patch } from "../api.js";
import { lineChart } from "../charts.js";
import { announce, clearErrors, field, fmt, fmtDate, fmtDateTime, h, pageTitle, reviewBadge, setFieldError, showApiError, stateBadge, table } from "../ui.js";
import { checkDemographics } from "./patient-new.js";
import { progressionSection } from "../clinical.js";

const DAY_S = 86_400;
const EDITABLE = ["family_name", "given_name", "birth_date", "sex", "height_cm", "weight_kg"];
const LABELS = { family_name: "Family name", given_name: "Given name", birth_date: "Birth date", sex: "Sex", height_cm: "Height", weight_kg: "Weight", mrn: "MRN" };

function age(birth) {
  const b = new Date(birth), now = new Date();
  return now.getFullYear() - b.getFullYear() - (now < new Date(now.getFullYear(), b.getMonth(), b.getDate()) ? 1 : 0);
}

function maxSpa(report) {
  const curves = (report && report.curves) || [];
  return curves.length ? Math.max(...curves.map((c) => Math.abs(c.spa_deg))) : null;
}

/**
 * The time axis of the trend: the scans' span with a margin, and at least ±30 days around a single scan (uPlot
 * would otherwise stretch one point over years and clip it at the edge).
 * @param {number[]} times [s]
 * @returns {[number, number]}
 */
export function trendRange(times) {
  const lo = Math.min(...times), hi = Math.max(...times);
  const margin = Math.max((hi - lo) * 0.08, 30 * DAY_S);
  return [lo - margin, hi + margin];
}

function facts(patient) {
  return h("dl", { class: "facts card", id: "patient-facts" },
    h("dt", {}, "MRN"), h("dd", {}, patient.mrn),
    h("dt", {}, "Born"), h("dd", {}, `${fmtDate(patient.birth_date)} (${age(patient.birth_date)} years)`),
    h("dt", {}, "Sex"), h("dd", {}, patient.sex),
    h("dt", {}, "Height"), h("dd", {}, fmt(patient.height_cm, 1, "cm")),
    h("dt", {}, "Weight"), h("dd", {}, fmt(patient.weight_kg, 1, "kg")),
    h("dt", {}, "BMI"), h("dd", { id: "patient-bmi" }, fmt(patient.bmi, 1, "kg/m²")));
}

function editForm(patient, onSaved, onCancel) {
  const form = h("form", { class: "card", id: "patient-edit", novalidate: true, "aria-labelledby": "edit-h" },
    h("h2", { id: "edit-h" }, "Edit demographics"),
    h("div", { class: "grid2" },
      field({ label: "Family name", name: "family_name", value: patient.family_name, required: true, autocomplete: "off" }),
      field({ label: "Given name", name: "given_name", value: patient.given_name, required: true, autocomplete: "off" }),
      field({ label: "Birth date", name: "birth_date", type: "date", value: patient.birth_date, required: true }),
      field({ label: "Sex", name: "sex", options: [["female", "female"], ["male", "male"], ["other", "other"], ["unknown", "unknown"]], value: patient.sex }),
      field({ label: "Height (cm)", name: "height_cm", type: "number", step: "0.1", value: patient.height_cm, required: true, inputmode: "decimal" }),
      field({ label: "Weight (kg)", name: "weight_kg", type: "number", step: "0.1", value: patient.weight_kg, required: true, inputmode: "decimal", help: "The BMI, and so the proposed force, follows height and weight" })),
    h("p", { class: "form-error", role: "alert" }),
    h("div", { class: "actions" },
      h("button", { type: "submit", class: "primary" }, "Save changes"),
      h("button", { type: "button", onclick: onCancel }, "Cancel")));
  form.addEventListener("submit", async (event) => {
    event.preventDefault();
    clearErrors(form);
    const data = Object.fromEntries(new FormData(form));
    const { errors } = checkDemographics({ ...data, mrn: patient.mrn });
    for (const [name, message] of Object.entries(errors)) setFieldError(form, name, message);
    if (Object.keys(errors).length) {
      form.querySelector("[aria-invalid]")?.focus();
      return;
    }
    const body = {};
    for (const name of EDITABLE) {
      const value = name === "height_cm" || name === "weight_kg" ? Number(data[name]) : data[name];
      if (value !== patient[name]) body[name] = value;
    }
    if (!Object.keys(body).length) {
      onCancel();
      return;
    }
    try {
      const saved = await patch(`/patients/${patient.id}`, body);
      announce(`Saved: ${Object.keys(body).map((k) => LABELS[k]).join(", ")}`);
      onSaved(saved);
    } catch (error) {
      showApiError(form, error);
    }
  });
  return form;
}

function historyList(events) {
  const rows = events.map((e) => {
    if (e.action === "create") return { at: e.at, who: e.username, what: "created the record" };
    const changes = Object.entries((e.detail && e.detail.changes) || {});
    const what = changes.length
      ? changes.map(([k, [before, after]]) => `${LABELS[k] || k}: ${before} → ${after}`).join("; ")
      : `changed ${((e.detail && e.detail.fields) || []).join(", ")}`;
    return { at: e.at, who: e.username, what };
  });
  return table("Changes to this record", [
    { label: "When", cell: (r) => fmtDateTime(r.at) },
    { label: "Who", cell: (r) => r.who },
    { label: "What", cell: (r) => r.what },
  ], rows, "No changes recorded.");
}

export async function render(main, [id]) {
  const [initial, scans, work] = await Promise.all([
    get(`/patients/${id}`),
    get(`/scans?patient_id=${id}&limit=50`),
    get(`/worklist?patient_id=${id}&limit=50`),
  ]);
  let patient = initial;
  const done = scans.items.filter((s) => s.state === "done").slice(0, 20);
  const details = await Promise.all(done.map((s) => get(`/scans/${s.id}`)));
  const measured = details.filter((s) => s.report && s.report.schema === "sonospine.report/1").reverse();
  const review = Object.fromEntries(work.items.map((i) => [i.scan_id, i.review]));

  const title = pageTitle(`${patient.family_name}, ${patient.given_name}`);
  const factsSlot = h("div", {}, facts(patient));
  const historySlot = h("div", { id: "patient-history" });
  async function loadHistory() {
    historySlot.replaceChildren(historyList(await get(`/patients/${patient.id}/history`)));
  }
  const edit = h("button", { type: "button", id: "edit-patient" }, "Edit demographics");
  edit.addEventListener("click", () => {
    edit.hidden = true;
    const form = editForm(patient, async (saved) => {
      patient = saved;
      title.textContent = `${patient.family_name}, ${patient.given_name}`;
      factsSlot.replaceChildren(facts(patient));
      edit.hidden = false;
      await loadHistory();
    }, () => {
      factsSlot.replaceChildren(facts(patient));
      edit.hidden = false;
    });
    factsSlot.replaceChildren(form);
    form.querySelector("input").focus();
  });

  main.append(
    h("p", { class: "crumbs" }, h("a", { href: "/patients" }, "Patients")),
    h("div", { class: "page-head" }, title,
      h("div", { class: "actions" }, edit, h("a", { class: "button primary", href: `/scans/new?patient=${patient.id}` }, "New scan"))),
    factsSlot,
  );

  const trend = h("div", { class: "chart", id: "angle-trend" });
  main.append(h("section", { "aria-labelledby": "trend-h" }, h("h2", { id: "trend-h" }, "Angles over time"), trend));
  let plot = null;
  if (measured.length) {
    const times = measured.map((s) => new Date(s.started_at || s.created_at).getTime() / 1000);
    plot = lineChart(trend, {
      title: "Largest Cobb estimate and SPA per scan",
      x: { time: true, label: "scan date", range: () => trendRange(times) },
      yLabel: "angle [°]",
      yRange: (_u, _min, max) => [0, Math.max(10, (max ?? 0) * 1.2)],
      series: [
        { label: "Cobb estimate [°]", points: { show: true, size: 8 } },
        { label: "SPA [°]", dash: [6, 4], points: { show: true, size: 8 } },
      ],
      height: 200,
    });
    plot.setData([times, measured.map((s) => s.report.max_cobb_estimate_deg ?? null), measured.map((s) => maxSpa(s.report))]);
    if (measured.length === 1) trend.append(h("p", { class: "help", id: "trend-note" }, "One measured scan so far: the trend appears with the next."));
  } else {
    trend.append(h("p", { class: "empty" }, "No measured scans yet: the trend appears after the first finished scan."));
  }

  const progression = await progressionSection(measured);
  if (progression) main.append(progression);

  const byId = Object.fromEntries(details.map((s) => [s.id, s]));
  main.append(
    h("section", { "aria-labelledby": "scans-h" },
      h("h2", { id: "scans-h" }, "Scans"),
      table(
        "Scans of this patient",
        [
          { label: "Scan", cell: (s) => h("a", { href: s.state === "running" || s.state === "stopping" ? `/scans/${s.id}/live` : `/scans/${s.id}` }, `#${s.id}`) },
          { label: "Date", cell: (s) => fmtDateTime(s.started_at || s.created_at) },
          { label: "State", cell: (s) => stateBadge(s.state) },
          { label: "Review", cell: (s) => reviewBadge((review[s.id] || { status: "none" }).status) },
          { label: "Force", cell: (s) => fmt(s.target_force_n, 1, "N") },
          { label: "Cobb estimate", cell: (s) => fmt(s.max_cobb_estimate_deg, 1, "°") },
          { label: "SPA", cell: (s) => fmt(maxSpa(byId[s.id] && byId[s.id].report), 1, "°") },
          { label: "Job", cell: (s) => s.job },
        ],
        scans.items,
        "No scans yet.",
      )),
    h("section", { "aria-labelledby": "history-h" }, h("h2", { id: "history-h" }, "Record history"), historySlot),
  );
  await loadHistory();
  return () => plot && plot.destroy();
}
