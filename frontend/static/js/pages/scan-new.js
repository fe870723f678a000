// New scan: patient, force proposed from the BMI preset (editable within limits, reason shown), approved gain
// model, robot, the scan region (marked on a depth image, or left to the simulated technician), and a pre-scan
// checklist that must be complete before Start is enabled.

import { get, post } from "../api.js";
import { navigate } from "../main.js";
import { clearErrors, field, fmt, h, pageTitle, setFieldError, showApiError, stopSummary } from "../ui.js";
import { orderFromParams, worklistPicker } from "../clinical.js";
import { regionMarker } from "../region-marker.js";

const CHECKS = [
  ["gel", "Ultrasound gel applied along the spine"],
  ["positioned", "Patient lying prone and positioned on the table"],
  ["estop", "Hardware emergency stop within reach"],
];
// An edited force stays within ±50 % of the preset's (and under the safety ceiling): a bigger change is a
// different preset, which belongs on the presets page.
const EDIT_RANGE = [0.5, 1.5];

export function forceLimits(proposal) {
  const ceiling = proposal.ceiling_n;
  if (proposal.target_force_n === null) return [0.5, ceiling];
  const p = proposal.target_force_n;
  return [Math.max(0.5, p * EDIT_RANGE[0]), Math.min(ceiling, p * EDIT_RANGE[1])];
}

export async function render(main, _match, params) {
  const patientId = Number(params.patient);
  main.append(h("p", { class: "crumbs" }, h("a", { href: "/patients" }, "Patients")), pageTitle("New scan"));
  if (!patientId) {
    main.append(h("p", {}, "Open a patient first, then choose ", h("em", {}, "New scan"), ". ", h("a", { href: "/patients" }, "Patients")), worklistPicker());
    return;
  }
  const [patient, proposal, models, robots] = await Promise.all([
    get(`/patients/${patientId}`),
    get(`/patients/${patientId}/force-proposal`),
    get("/gain-models?approved=true&limit=100"),
    get("/robots?limit=100"),
  ]);
  const [low, high] = forceLimits(proposal);
  const proposed = proposal.target_force_n;

  const force = field({
    label: "Target force (N)",
    name: "target_force_n",
    type: "number",
    step: "0.5",
    min: low.toFixed(1),
    max: high.toFixed(1),
    value: proposed ?? "",
    required: true,
    inputmode: "decimal",
    help: `Allowed ${low.toFixed(1)}–${high.toFixed(1)} N` + (proposed !== null ? " (±50 % of the preset, under the safety ceiling)" : ` (safety ceiling ${proposal.ceiling_n} N)`),
  });
  const modelField = field({
    label: "Impedance gain model",
    name: "gain_model_id",
    options: [...models.items.map((m) => [String(m.id), `${m.name} (#${m.id})`]), ["", "Documented default gains"]],
    value: models.items.length ? String(models.items[0].id) : "",
    help: "Approved models only",
  });
  const idle = robots.items.filter((r) => r.activity === "idle");
  const robotField = field({
    label: "Robot",
    name: "robot_id",
    options: robots.items.map((r) => [String(r.id), `${r.name} (${r.kind === "sim" ? "simulated" : "xArm " + (r.address || "")}) — ${r.activity}`]),
    value: idle.length ? String(idle[0].id) : robots.items.length ? String(robots.items[0].id) : "",
  });
  // A busy robot can't be chosen; a stopped one can, so the form says why it can't start on it.
  for (const option of robotField.input.options) {
    const robot = robots.items.find((r) => String(r.id) === option.value);
    if (robot && robot.activity !== "idle" && robot.activity !== "stopped") option.disabled = true;
  }
  const robotStop = h("div", { class: "card stop-notice", id: "robot-stopped", role: "status", hidden: true });
  robotField.input.setAttribute("aria-describedby", `${robotField.input.getAttribute("aria-describedby")} robot-stopped`);
  const chosenRobot = () => robots.items.find((r) => String(r.id) === robotField.input.value);
  function showRobotStop() {
    const latch = chosenRobot()?.stop_latched;
    robotStop.hidden = !latch;
    robotStop.replaceChildren(...(latch
      ? [h("h3", {}, `Robot ${chosenRobot().name} is stopped`),
        h("p", {}, `${stopSummary(latch)}.`),
        h("p", {}, "It stays stopped until a person acknowledges the stop on the ", h("a", { href: "/robots" }, "Robots page"), ".")]
      : []));
    return latch;
  }
  const region = regionMarker(() => (robotField.input.value ? Number(robotField.input.value) : null), () => check());
  robotField.input.addEventListener("change", () => region.forget());
  const start = h("button", { type: "submit", class: "primary big", disabled: true, id: "start-scan" }, "Start scan");
  const checklist = h(
    "fieldset",
    { class: "checklist" },
    h("legend", {}, "Before starting"),
    CHECKS.map(([name, text]) => h("div", {}, h("input", { type: "checkbox", id: `check-${name}`, name: `check_${name}` }), h("label", { for: `check-${name}` }, text))),
  );
  const why = h("p", { class: "help", id: "start-why", "aria-live": "polite" });
  const form = h(
    "form",
    { class: "card", novalidate: true },
    h("dl", { class: "facts" },
      h("dt", {}, "Patient"), h("dd", {}, `${patient.family_name}, ${patient.given_name} (MRN ${patient.mrn})`),
      params.accession ? [h("dt", {}, "Order"), h("dd", { id: "scan-order" }, `accession ${params.accession} (from the worklist)`)] : "",
      h("dt", {}, "BMI"), h("dd", {}, fmt(proposal.bmi, 1, "kg/m²")),
      h("dt", {}, "Force preset"), h("dd", { id: "force-reason" }, proposal.reason)),
    force,
    modelField,
    robotField,
    robotStop,
    region.element,
    checklist,
    h("p", { class: "form-error", role: "alert" }),
    h("div", { class: "actions" }, start, h("a", { class: "button", href: `/patients/${patientId}` }, "Cancel")),
    why,
  );

  function check() {
    const value = Number(force.input.value);
    let problem = "";
    if (force.input.value === "" || !Number.isFinite(value)) problem = "Enter the target force";
    else if (value < low - 1e-9 || value > high + 1e-9) problem = `Must be within ${low.toFixed(1)}–${high.toFixed(1)} N`;
    setFieldError(form, "target_force_n", problem);
    const missing = CHECKS.filter(([name]) => !form.querySelector(`#check-${name}`).checked);
    const noRobot = !robotField.input.value || robotField.input.selectedOptions[0]?.disabled;
    const stopped = showRobotStop();
    const halfMarked = region.incomplete();
    start.disabled = Boolean(problem || missing.length || noRobot || stopped || halfMarked);
    why.textContent = problem
      ? "Start is disabled: fix the force."
      : halfMarked
        ? "Start is disabled: click the end of the scan region, or clear the marks."
        : noRobot
        ? "Start is disabled: no idle robot."
        : stopped
          ? `Start is disabled: robot ${chosenRobot().name} is stopped (${stopped.reason}); acknowledge the stop on the Robots page first.`
          : missing.length
            ? `Start is disabled until the checklist is complete (${missing.length} of ${CHECKS.length} left).`
            : "Ready to start.";
    return !start.disabled;
  }
  form.addEventListener("input", check);
  form.addEventListener("change", check);
  form.addEventListener("submit", async (event) => {
    event.preventDefault();
    clearErrors(form);
    if (!check()) return;
    const value = Number(force.input.value);
    /** @type {Record<string, any>} */
    const body = { patient_id: patientId, robot_id: Number(robotField.input.value), ...orderFromParams(params) };
    if (proposal.preset) body.preset_id = proposal.preset.id;
    if (proposed === null || Math.abs(value - proposed) > 1e-9) body.target_force_n = value;
    if (modelField.input.value) body.gain_model_id = Number(modelField.input.value);
    const marks = region.value();
    if (marks) body.region_marks = marks;
    start.disabled = true;
    try {
      const scan = await post("/scans", body);
      await post(`/scans/${scan.id}/start`);
      navigate(`/scans/${scan.id}/live`);
    } catch (error) {
      if (String(error.message).startsWith("region_marks.")) region.showError(error);
      else showApiError(form, error);
      check();
    }
  });
  check();
  main.append(form);
}
