// Robots: simulated or xArm, what each is doing, a stop that is always accepted, a latched stop to acknowledge
// (after an aborted scan nothing starts on the robot until a person does), and (technicians) adding one.

import { ApiError, get, post, session } from "../api.js";
import { announce, clearErrors, confirmDialog, field, fmtDateTime, h, pageTitle, showApiError, stopSummary, table } from "../ui.js";

const BADGE = { idle: "ready", stopped: "stopped" };

/** A latched robot, plainly: why and when it stopped, the scan, and the button that releases it. */
function stopNotice(robot, onAcknowledged) {
  const latch = robot.stop_latched;
  const headingId = `stopped-${robot.id}-h`;
  const acknowledge = h("button", {
    type: "button",
    class: "primary",
    "aria-label": `Acknowledge stop of robot ${robot.name}`,
    onclick: async () => {
      const { ok, note } = await confirmDialog({
        title: `Acknowledge the stop of ${robot.name}?`,
        text: [
          `${stopSummary(latch)}.`,
          "Check that the probe is retracted, the arm is clear and the patient is fine. Acknowledging makes the robot available again; it does not move it.",
        ],
        confirmLabel: "Acknowledge stop",
        noteLabel: "Note (optional)",
      });
      if (!ok) return;
      try {
        await post(`/robots/${robot.id}/acknowledge`, note ? { note } : {});
        announce(`Stop of robot ${robot.name} acknowledged; it is ready for the next scan`);
      } catch (error) {
        announce(error instanceof ApiError ? error.message : String(error), "error");
      }
      onAcknowledged();
    },
  }, "Acknowledge stop");
  return h("section", { class: "card stop-notice", "aria-labelledby": headingId, dataset: { robot: robot.name } },
    h("h2", { id: headingId }, `Robot ${robot.name} is stopped`),
    h("dl", { class: "facts" },
      h("dt", {}, "Reason"), h("dd", { class: "stop-reason" }, latch.reason),
      h("dt", {}, "Stopped at"), h("dd", {}, fmtDateTime(latch.at)),
      h("dt", {}, "Scan"), h("dd", {}, latch.scan_id ? h("a", { href: `/scans/${latch.scan_id}` }, `scan #${latch.scan_id}`) : "—")),
    h("p", {}, "No scan or teach session starts on this robot until a person acknowledges the stop."),
    h("div", { class: "actions" }, acknowledge));
}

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
      ...robots.items.filter((r) => r.stop_latched).map((r) => stopNotice(r, load)),
      table("Robots", [
        { label: "Name", cell: (r) => r.name },
        { label: "Kind", cell: (r) => (r.kind === "sim" ? "simulation" : "xArm 6") },
        { label: "Connection", cell: connection },
        { label: "Activity", cell: (r) => h("span", { class: `badge state-${BADGE[r.activity] || "running"}` }, r.activity) },
        { label: "Now", cell: (r) => (r.active_scan_id ? h("a", { href: `/scans/${r.active_scan_id}/live` }, `scan #${r.active_scan_id}`) : r.recording_session_id ? h("a", { href: `/demonstrations/${r.recording_session_id}` }, `teach session #${r.recording_session_id}`) : r.stop_latched ? stopSummary(r.stop_latched) : "—") },
        {
          label: "Stop",
          cell: (r) => h("button", {
            type: "button",
            class: "danger",
            "aria-label": `Stop robot ${r.name}`,
            onclick: async () => {
              const result = await post(`/robots/${r.id}/stop`);
              announce(result.message);
              await load();
              if (result.stopped_scan_id) followStop(r.id);
            },
          }, "Stop"),
        },
      ], robots.items, "No robots yet."),
      h("p", { class: "help" }, "Stop is a controlled software stop (lift off, retract); it is not the hardware emergency stop."),
    );
  }
  // After a stop the scan retracts for a few seconds, then ends (and latches the robot's stop): show that end.
  let following = null;
  function followStop(robotId, deadline = Date.now() + 60_000) {
    clearTimeout(following);
    following = setTimeout(async () => {
      if (!list.isConnected) return;
      const robot = await get(`/robots/${robotId}`).catch(() => null);
      if (robot && robot.active_scan_id && Date.now() < deadline) return followStop(robotId, deadline);
      await load();
    }, 1000);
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
