// Patient page: demographics, previous scans with their angles, and the trend of the angles over time.

import { get } from "../api.js";
import { lineChart } from "../charts.js";
import { fmt, fmtDate, fmtDateTime, h, pageTitle, stateBadge, table } from "../ui.js";
import { progressionSection } from "../clinical.js";

function age(birth) {
  const b = new Date(birth), now = new Date();
  return now.getFullYear() - b.getFullYear() - (now < new Date(now.getFullYear(), b.getMonth(), b.getDate()) ? 1 : 0);
}

function maxSpa(report) {
  const curves = (report && report.curves) || [];
  return curves.length ? Math.max(...curves.map((c) => Math.abs(c.spa_deg))) : null;
}

export async function render(main, [id]) {
  const [patient, scans] = await Promise.all([get(`/patients/${id}`), get(`/scans?patient_id=${id}&limit=50`)]);
  const done = scans.items.filter((s) => s.state === "done").slice(0, 20);
  const details = await Promise.all(done.map((s) => get(`/scans/${s.id}`)));
  const measured = details.filter((s) => s.report && s.report.schema === "sonospine.report/1").reverse();

  main.append(
    h("p", { class: "crumbs" }, h("a", { href: "/patients" }, "Patients")),
    h("div", { class: "page-head" },
      pageTitle(`${patient.family_name}, ${patient.given_name}`),
      h("a", { class: "button primary", href: `/scans/new?patient=${patient.id}` }, "New scan")),
    h("dl", { class: "facts card" },
      h("dt", {}, "MRN"), h("dd", {}, patient.mrn),
      h("dt", {}, "Born"), h("dd", {}, `${fmtDate(patient.birth_date)} (${age(patient.birth_date)} years)`),
      h("dt", {}, "Sex"), h("dd", {}, patient.sex),
      h("dt", {}, "Height"), h("dd", {}, fmt(patient.height_cm, 1, "cm")),
      h("dt", {}, "Weight"), h("dd", {}, fmt(patient.weight_kg, 1, "kg")),
      h("dt", {}, "BMI"), h("dd", { id: "patient-bmi" }, fmt(patient.bmi, 1, "kg/m²"))),
  );

  const trend = h("div", { class: "chart", id: "angle-trend" });
  main.append(h("section", { "aria-labelledby": "trend-h" }, h("h2", { id: "trend-h" }, "Angles over time"), trend));
  let plot = null;
  if (measured.length) {
    plot = lineChart(trend, {
      title: "Largest Cobb estimate and SPA per scan",
      x: { time: true, label: "scan date" },
      yLabel: "angle [°]",
      series: [
        { label: "Cobb estimate [°]", points: { show: true, size: 7 } },
        { label: "SPA [°]", dash: [6, 4], points: { show: true, size: 7 } },
      ],
      height: 200,
    });
    plot.setData([
      measured.map((s) => new Date(s.started_at || s.created_at).getTime() / 1000),
      measured.map((s) => s.report.max_cobb_estimate_deg ?? null),
      measured.map((s) => maxSpa(s.report)),
    ]);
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
          { label: "Force", cell: (s) => fmt(s.target_force_n, 1, "N") },
          { label: "Cobb estimate", cell: (s) => fmt(s.max_cobb_estimate_deg, 1, "°") },
          { label: "SPA", cell: (s) => fmt(maxSpa(byId[s.id] && byId[s.id].report), 1, "°") },
          { label: "Job", cell: (s) => s.job },
        ],
        scans.items,
        "No scans yet.",
      )),
  );
  return () => plot && plot.destroy();
}
