// Robots: simulated or xArm, what each is doing, a stop that is always accepted, and (technicians) adding one.

import { get, post, session } from "../api.js";
import { clearErrors, field, h, pageTitle, showApiError, table, announce } from "../ui.js";

function connection(robot) {
  if (robot.kind === "sim") return "simulated — started with each scan or teach session";
  return `xArm at ${robot.address} — connected when a scan or teach session starts`;
}

export async function render(main) {
  const role = session.load().role;
  const canEdit = role === "admin" || role === "technician";
  const list = h("div", { id: "robot-list" });
  main.append(pageTitle("Robots"), list);

  async function load() {
    const robots = await get("/robots?limit=100");
    list.replaceChildren(
      table("Robots", [
        { label: "Name", cell: (r) => r.name },
        { label: "Kind", cell: (r) => (r.kind === "sim" ? "simulation" : "xArm 6") },
        { label: "Connection", cell: connection },
        { label: "Activity", cell: (r) => h("span", { class: `badge state-${r.activity === "idle" ? "ready" : "running"}` }, r.activity) },
        { label: "Now", cell: (r) => (r.active_scan_id ? h("a", { href: `/scans/${r.active_scan_id}/live` }, `scan #${r.active_scan_id}`) : r.recording_session_id ? h("a", { href: `/demonstrations/${r.recording_session_id}` }, `teach session #${r.recording_session_id}`) : "—") },
        {
          label: "Stop",
          cell: (r) => h("button", {
            type: "button",
            class: "danger",
            "aria-label": `Stop robot ${r.name}`,
            onclick: async () => {
              const result = await post(`/robots/${r.id}/stop`);
              announce(result.message);
              load();
            },
          }, "Stop"),
        },
      ], robots.items, "No robots yet."),
      h("p", { class: "help" }, "Stop is a controlled software stop (lift off, retract); it is not the hardware emergency stop."),
    );
  }
  await load();

  if (!canEdit) return;
  const kind = field({ label: "Kind", name: "kind", options: [["sim", "simulation"], ["xarm", "xArm 6"]], value: "sim" });
  const address = field({ label: "Address (xArm only)", name: "address", help: "IP or host name of the xArm controller box", disabled: true });
  kind.input.addEventListener("change", () => {
    address.input.disabled = kind.input.value !== "xarm";
    if (address.input.disabled) address.input.value = "";
  });
  const form = h(
    "form",
    { class: "card", novalidate: true, "aria-labelledby": "add-robot-h" },
    h("h2", { id: "add-robot-h" }, "Add a robot"),
    h("div", { class: "grid2" }, field({ label: "Name", name: "name", required: true }), kind, address),
    h("p", { class: "form-error", role: "alert" }),
    h("button", { type: "submit", class: "primary" }, "Add robot"),
  );
  form.addEventListener("submit", async (event) => {
    event.preventDefault();
    clearErrors(form);
    const data = Object.fromEntries(new FormData(form));
    const body = { name: data.name, kind: data.kind };
    if (data.kind === "xarm") body.address = data.address;
    try {
      await post("/robots", body);
      form.reset();
      address.input.disabled = true;
      announce(`Robot ${body.name} added`);
      await load();
    } catch (error) {
      showApiError(form, error);
    }
  });
  main.append(form);
}
