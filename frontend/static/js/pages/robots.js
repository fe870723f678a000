// Robots: simulated or xArm, what each is doing, a stop that is always accepted, a latched stop to acknowledge
// (after an aborted scan nothing starts on the robot until a person does), and (technicians) adding one and
// editing what was measured on it (its calibration) and switching its 3D Slicer stream on or off.

import { ApiError, get, patch, post, session } from "../api.js";
import { announce, clearErrors, confirmDialog, field, fmt, fmtDateTime, h, pageTitle, showApiError, stopSummary, table } from "../ui.js";

const BADGE = { idle: "ready", stopped: "stopped" };

/** Numbers typed by a person: blank is none (the robot model's nominal value); anything else must be `count` numbers. */
function numbers(text, count, what) {
  const parts = text.trim() ? text.trim().split(/[\s,;]+/) : [];
  if (!parts.length) return null;
  const values = parts.map(Number);
  if (values.length !== count || values.some((v) => !Number.isFinite(v))) {
    throw new Error(`${what}: give ${count} numbers (got ${JSON.stringify(text.trim())}), or leave it blank for the nominal value`);
  }
  return values;
}

/** The calibration form of one robot: the probe mount, the F/T sensor's bias, the probe's mass, a note. */
function calibrationEditor(robot, onSaved) {
  const c = robot.calibration || {};
  const mount = field({
    label: "Probe mount T_flange_probe",
    name: "T_flange_probe",
    type: "textarea",
    rows: 4,
    spellcheck: "false",
    help: "4 × 4 transform flange → probe tip in metres, 16 numbers row by row; blank: the nominal mount",
    value: c.T_flange_probe ? c.T_flange_probe.map((row) => row.join(" ")).join("\n") : "",
  });
  const bias = field({ label: "F/T bias", name: "ft_bias", help: "Fx Fy Fz [N] Tx Ty Tz [N·m]; blank: none", value: c.ft_bias ? c.ft_bias.join(" ") : "" });
  const mass = field({ label: "Probe mass (kg)", name: "probe_mass_kg", type: "number", step: "any", value: c.probe_mass_kg ?? "" });
  const notes = field({ label: "Notes", name: "notes", value: c.notes || "", maxlength: 500 });
  const form = h(
    "form",
    { class: "card", novalidate: true, "aria-label": `Calibration of ${robot.name}` },
    h("h2", {}, `Calibration of ${robot.name}`),
    h("div", { class: "grid2" }, mount, bias, mass, notes),
    h("p", { class: "form-error", role: "alert" }),
    h("button", { type: "submit", class: "primary" }, "Save calibration"),
  );
  form.addEventListener("submit", async (event) => {
    event.preventDefault();
    clearErrors(form);
    let calibration;
    try {
      const flat = numbers(mount.input.value, 16, "T_flange_probe");
      calibration = {
        T_flange_probe: flat && [0, 4, 8, 12].map((i) => flat.slice(i, i + 4)),
        ft_bias: numbers(bias.input.value, 6, "ft_bias"),
        probe_mass_kg: mass.input.value === "" ? null : Number(mass.input.value),
        notes: notes.input.value,
      };
    } catch (error) {
      form.querySelector(".form-error").textContent = error.message;
      return;
    }
    try {
      await patch(`/robots/${robot.id}`, { calibration });
      announce(`Calibration of ${robot.name} saved`);
      await onSaved();
    } catch (error) {
      showApiError(form, error);
    }
  });
  return form;
}

/** The robot's 3D Slicer stream in a few words: "off", or where Slicer connects and whether that is this machine only. */
function slicerStreamText(robot) {
  const s = robot.slicer_stream;
  if (!s || !s.enabled) return "off";
  const where = s.host.includes(":") ? `[${s.host}]:${s.port}` : `${s.host}:${s.port}`;
  return `on — ${where} (${s.allow_remote ? "remote allowed: the images leave this machine" : "loopback"})`;
}

/** Switch one robot's 3D Slicer stream on or off and set its port; the rest of the setting is sent as it is. */
function slicerStreamEditor(robot, onSaved) {
  const current = robot.slicer_stream;
  const enabled = h("input", { type: "checkbox", id: `slicer-enabled-${robot.id}`, name: "enabled", checked: current.enabled });
  const port = field({ label: "Port", name: "port", type: "number", min: 1024, max: 65535, step: 1, value: current.port, help: "TCP port 3D Slicer's OpenIGTLinkIF connects to as a client, 1024–65535 (PLUS Server takes 18944)" });
  const form = h(
    "form",
    { class: "card", novalidate: true, "aria-label": `3D Slicer stream of ${robot.name}` },
    h("h2", {}, `3D Slicer stream of ${robot.name}`),
    h("p", {}, `Now: ${slicerStreamText(robot)}. Scans on this robot send their tracked frames to 3D Slicer (OpenIGTLink) while the stream is on. OpenIGTLink has no authentication, so ${current.allow_remote ? `this robot's stream may listen on ${current.host}, off this machine (set through the API)` : `the stream listens on ${current.host}, this machine only`}.`),
    h("div", {}, enabled, " ", h("label", { for: enabled.id }, "Stream scans to 3D Slicer")),
    port,
    h("p", { class: "form-error", role: "alert" }),
    h("button", { type: "submit", class: "primary" }, "Save stream setting"),
  );
  form.addEventListener("submit", async (event) => {
    event.preventDefault();
    clearErrors(form);
    const slicer_stream = { ...current, enabled: enabled.checked, port: Number(port.input.value) };
    try {
      await patch(`/robots/${robot.id}`, { slicer_stream });
      announce(`3D Slicer stream of ${robot.name} ${slicer_stream.enabled ? "on" : "off"}`);
      form.remove(); // the table shows the new setting
      await onSaved();
    } catch (error) {
      showApiError(form, error);
    }
  });
  return form;
}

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

/** The key values of one calibration summary: the probe's lag and pixel spacing, or where the camera is. */
function calibrationValues(c) {
  if (c.kind === "probe") {
    return `lag ${fmt(c.lag_ms, 1, "ms")} · spacing ${fmt(c.spacing_lateral_mm, 4)} × ${fmt(c.spacing_axial_mm, 4)} mm/px`;
  }
  const at = (c.translation_m || []).map((v) => fmt(v, 3)).join(", ");
  return `at (${at}) m${c.residual_mm === null || c.residual_mm === undefined ? "" : ` · fit ${fmt(c.residual_mm, 2, "mm")}`}`;
}

/** The calibrations each robot's scans use now (the newest version of each kind); the history is in the API. */
function calibrationTable(robots) {
  const rows = robots.flatMap((r) => ["probe", "camera"].filter((k) => r.calibrations && r.calibrations[k]).map((k) => ({ robot: r, c: r.calibrations[k] })));
  return h("section", { class: "card", "aria-labelledby": "calibrations-h" },
    h("h2", { id: "calibrations-h" }, "Calibrations in use"),
    table("Calibrations in use", [
      { label: "Robot", cell: (row) => row.robot.name },
      { label: "Kind", cell: (row) => `${row.c.kind} (${row.c.device})` },
      { label: "Version", cell: (row) => `v${row.c.version}` },
      { label: "Method", cell: (row) => row.c.method },
      { label: "Measured", cell: (row) => fmtDateTime(row.c.measured_at) },
      { label: "Values", cell: (row) => calibrationValues(row.c) },
    ], rows, "No calibration submitted yet: scans use the probe's and the camera mount's nominal values."),
    h("p", { class: "help" }, "A new calibration is a new version (older ones are kept): ", h("code", {}, "sonospine robots calibration add ROBOT FILE --by YOU"), "."));
}

function connection(robot) {
  if (robot.kind === "sim") return "simulated — started with each scan or teach session";
  return `xArm at ${robot.address} — connected when a scan or teach session starts`;
}

export async function render(main) {
  const role = session.load().role;
  const canEdit = role === "admin" || role === "technician";
  const list = h("div", { id: "robot-list" });
  const editor = h("div", { id: "calibration-editor" }); // the calibration or the stream form of one robot
  main.append(pageTitle("Robots"), list, editor);

  async function load() {
    const robots = await get("/robots?limit=100");
    list.replaceChildren(
      ...robots.items.filter((r) => r.stop_latched).map((r) => stopNotice(r, load)),
      table("Robots", [
        { label: "Name", cell: (r) => r.name },
        { label: "Kind", cell: (r) => (r.kind === "sim" ? "simulation" : "xArm 6") },
        { label: "Connection", cell: connection },
        {
          label: "3D Slicer stream",
          cell: (r) => h("span", {}, slicerStreamText(r), ...(canEdit
            ? [" · ", h("button", {
              type: "button",
              class: "link",
              "aria-label": `Edit the 3D Slicer stream of ${r.name}`,
              onclick: () => editor.replaceChildren(slicerStreamEditor(r, load)),
            }, "edit")]
            : [])),
        },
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
        ...(canEdit
          ? [{
            label: "Calibration",
            cell: (r) => h("button", {
              type: "button",
              class: "link",
              "aria-label": `Edit the calibration of ${r.name}`,
              onclick: () => editor.replaceChildren(calibrationEditor(r, load)),
            }, r.calibration && (r.calibration.T_flange_probe || r.calibration.ft_bias) ? "measured · edit" : "nominal · edit"),
          }]
          : []),
      ], robots.items, "No robots yet."),
      h("p", { class: "help" }, "Stop is a controlled software stop (lift off, retract); it is not the hardware emergency stop."),
      calibrationTable(robots.items),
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
  const address = field({ label: "Address (xArm only)", name: "address", help: "IP address of the xArm controller box (host names are refused: what they resolve to can change)", disabled: true });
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
