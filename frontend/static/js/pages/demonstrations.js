// Teach sessions: the list, and starting one on a robot (the robot is in teach mode until the session stops).

import { get, post } from "../api.js";
import { navigate } from "../main.js";
import { clearErrors, field, fmtDateTime, h, pageTitle, showApiError, stateBadge, table } from "../ui.js";

export async function render(main) {
  const [sessions, robots, models] = await Promise.all([
    get("/demonstrations/sessions?limit=100"),
    get("/robots?limit=100"),
    get("/gain-models?limit=100"),
  ]);
  const robotName = Object.fromEntries(robots.items.map((r) => [r.id, r.name]));
  const robot = field({
    label: "Robot",
    name: "robot_id",
    options: robots.items.map((r) => [String(r.id), `${r.name} (${r.kind === "sim" ? "simulated" : "xArm"}) — ${r.activity}`]),
    value: String((robots.items.find((r) => r.activity === "idle") || robots.items[0] || {}).id ?? ""),
  });
  const form = h(
    "form",
    { class: "card", novalidate: true, "aria-labelledby": "start-h" },
    h("h2", { id: "start-h" }, "Start a teach session"),
    h("div", { class: "grid2" },
      robot,
      field({ label: "Phantom", name: "phantom_name", value: "parametric-back", required: true, help: "What the probe is guided over" }),
      field({ label: "Notes", name: "notes", help: "Optional" })),
    h("p", { class: "form-error", role: "alert" }),
    h("button", { type: "submit", class: "primary" }, "Start teach session"),
  );
  form.addEventListener("submit", async (event) => {
    event.preventDefault();
    clearErrors(form);
    const data = Object.fromEntries(new FormData(form));
    try {
      const s = await post("/demonstrations/sessions", { robot_id: Number(data.robot_id), subject_kind: "phantom", phantom_name: data.phantom_name, notes: data.notes });
      navigate(`/demonstrations/${s.id}`);
    } catch (error) {
      showApiError(form, error);
    }
  });
  main.append(
    pageTitle("Demonstrations"),
    form,
    h("h2", {}, "Teach sessions"),
    table("Teach sessions", [
      { label: "Session", cell: (s) => h("a", { href: `/demonstrations/${s.id}` }, `#${s.id}`) },
      { label: "Robot", cell: (s) => robotName[s.robot_id] || s.robot_id },
      { label: "Subject", cell: (s) => s.phantom_name || `patient ${s.patient_id}` },
      { label: "State", cell: (s) => stateBadge(s.state) },
      { label: "Demonstrations", cell: (s) => String(s.demonstrations) },
      { label: "Started", cell: (s) => fmtDateTime(s.started_at) },
    ], sessions.items, "No teach sessions yet."),
    h("h2", {}, "Gain models"),
    table("Gain models", [
      { label: "Model", cell: (m) => h("a", { href: `/gain-models/${m.id}` }, m.name) },
      { label: "State", cell: (m) => stateBadge(m.state) },
      { label: "Approved", cell: (m) => (m.approved ? fmtDateTime(m.approved_at) : "no") },
      { label: "Demonstrations", cell: (m) => String(m.demonstration_ids.length) },
    ], models.items, "No gain models yet."),
  );
}
