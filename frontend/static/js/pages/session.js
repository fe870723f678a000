// One teach session: record demonstrations (in simulation, by the seeded simulated expert), pick some, fit a gain
// model with a progress bar, then open it to look at the fit and approve it.

import { get, post, sceneSrc } from "../api.js";
import { announce, clearErrors, field, fmt, fmtDateTime, h, pageTitle, showApiError, stateBadge } from "../ui.js";

const POLL_MS = 400;

export async function render(main, [id]) {
  let timer = null;
  const s = await get(`/demonstrations/sessions/${id}`);
  const robot = await get(`/robots/${s.robot_id}`);
  const list = h("div", { id: "demo-list" });
  const stateEl = h("span", { id: "session-state" }, stateBadge(s.state));
  main.append(
    h("p", { class: "crumbs" }, h("a", { href: "/demonstrations" }, "Demonstrations")),
    pageTitle(`Teach session #${s.id}`),
    h("dl", { class: "facts card" },
      h("dt", {}, "Robot"), h("dd", {}, `${robot.name} (${robot.kind === "sim" ? "simulated" : "xArm"})`),
      h("dt", {}, "Subject"), h("dd", {}, s.phantom_name || `patient ${s.patient_id}`),
      h("dt", {}, "State"), h("dd", {}, stateEl),
      h("dt", {}, "Started"), h("dd", {}, fmtDateTime(s.started_at))),
  );

  // Recording -------------------------------------------------------------------------------------------------
  const record = h(
    "form",
    { class: "card", novalidate: true, "aria-labelledby": "record-h" },
    h("h2", { id: "record-h" }, "Record demonstrations"),
    robot.kind === "sim"
      ? h("p", {}, "In simulation the seeded simulated expert guides the probe over the phantom's back in teach mode; each run is sampled at 20 Hz.")
      : h("p", {}, "On the xArm, guide the probe by hand in teach mode with the recorder running; recordings appear below."),
    h("div", { class: "grid2" },
      field({ label: "How many", name: "count", type: "number", value: 2, min: 1, max: 20, required: true }),
      field({ label: "Seed", name: "seed", type: "number", value: 0, min: 0, help: "Same seed, same demonstrations" })),
    h("p", { class: "form-error", role: "alert" }),
    h("div", { class: "actions" },
      h("button", { type: "submit", class: "primary", id: "record", disabled: robot.kind !== "sim" || s.state !== "recording" }, "Record in simulation"),
      h("button", { type: "button", id: "stop-session", disabled: s.state !== "recording", onclick: stopSession }, "Stop session")),
  );
  record.addEventListener("submit", async (event) => {
    event.preventDefault();
    clearErrors(record);
    const data = Object.fromEntries(new FormData(record));
    const button = record.querySelector("#record");
    button.disabled = true;
    button.textContent = "Recording…";
    try {
      const made = await post(`/demonstrations/sessions/${id}/simulate`, { count: Number(data.count), seed: Number(data.seed) });
      announce(`${made.length} demonstration(s) recorded`);
      await loadDemos();
    } catch (error) {
      showApiError(record, error);
    } finally {
      button.disabled = false;
      button.textContent = "Record in simulation";
    }
  });
  async function stopSession() {
    try {
      const stopped = await post(`/demonstrations/sessions/${id}/stop`);
      stateEl.replaceChildren(stateBadge(stopped.state));
      record.querySelector("#record").disabled = true;
      record.querySelector("#stop-session").disabled = true;
      announce("Teach session stopped; the robot left teach mode");
    } catch (error) {
      showApiError(record, error);
    }
  }

  // Fitting ---------------------------------------------------------------------------------------------------
  const progress = h("progress", { id: "fit-progress", max: 1, value: 0, "aria-label": "Fitting progress" });
  const progressText = h("span", { id: "fit-status", "aria-live": "polite" });
  const fit = h(
    "form",
    { class: "card", novalidate: true, "aria-labelledby": "fit-h" },
    h("h2", { id: "fit-h" }, "Fit a gain model"),
    h("div", { class: "grid2" },
      field({ label: "Model name", name: "name", value: `session ${id} model`, required: true }),
      field({ label: "GMM components", name: "components", type: "number", value: 4, min: 1, max: 12 })),
    h("p", { class: "help", id: "fit-selection" }, "Pick at least one demonstration above."),
    h("p", { class: "form-error", role: "alert" }),
    h("div", { class: "actions" }, h("button", { type: "submit", class: "primary", id: "fit", disabled: true }, "Fit gain model"), h("div", { class: "progress-row" }, progress, progressText)),
  );
  fit.addEventListener("submit", async (event) => {
    event.preventDefault();
    clearErrors(fit);
    const data = Object.fromEntries(new FormData(fit));
    const ids = [...list.querySelectorAll("input[type=checkbox]:checked")].map((c) => Number(c.value));
    try {
      const model = await post("/gain-models", { name: data.name, session_id: Number(id), demonstration_ids: ids, components: Number(data.components) });
      fit.querySelector("#fit").disabled = true;
      poll(model.id);
    } catch (error) {
      showApiError(fit, error);
    }
  });
  function poll(modelId) {
    timer = setTimeout(async () => {
      const model = await get(`/gain-models/${modelId}`);
      progress.value = model.progress;
      progressText.textContent = `${model.state} — ${fmt(100 * model.progress, 0)} %`;
      if (model.state === "fitting") return poll(modelId);
      if (model.state === "ready") {
        progressText.replaceChildren(`Fitted. `, h("a", { href: `/gain-models/${model.id}`, id: "open-model" }, `Open ${model.name}`));
      } else {
        progressText.textContent = `Fit failed: ${model.error}`;
      }
    }, POLL_MS);
  }

  function updateSelection() {
    const n = list.querySelectorAll("input[type=checkbox]:checked").length;
    fit.querySelector("#fit").disabled = n === 0;
    fit.querySelector("#fit-selection").textContent = n ? `${n} demonstration(s) selected.` : "Pick at least one demonstration above.";
  }

  let shown = -1;
  async function loadDemos() {
    const demos = await get(`/demonstrations/sessions/${id}/demonstrations`);
    if (demos.length === shown) return; // nothing new: keep the person's selection as it is
    const unchecked = new Set([...list.querySelectorAll("input[type=checkbox]:not(:checked)")].map((c) => c.value));
    shown = demos.length;
    if (!demos.length) {
      list.replaceChildren(h("p", { class: "empty" }, "No demonstrations yet."));
    } else {
      list.replaceChildren(
        h("fieldset", { class: "checklist" },
          h("legend", {}, "Demonstrations (pick the ones to fit)"),
          demos.map((d) => h("div", {},
            h("input", { type: "checkbox", id: `demo-${d.id}`, value: d.id, checked: !unchecked.has(String(d.id)) }),
            h("label", { for: `demo-${d.id}` }, `#${d.seq}: ${fmt(d.duration_s, 1)} s, ${d.samples} samples (${d.format})`)))),
      );
    }
    updateSelection();
  }
  list.addEventListener("change", updateSelection);

  // Guiding by hand in the 3D view (simulated robots): the scene shows a handle at the probe while the session
  // records; its "Start recording" / "Stop and save" store demonstrations here, so the list is refreshed.
  let refresh = null;
  if (robot.kind === "sim" && s.state === "recording") {
    const teachScene = h("iframe", { id: "teach-scene", class: "teach-scene", title: "3D scene with the teach handle" });
    sceneSrc().then((src) => {
      teachScene.src = src; // a single-use ticket in the URL, never the token
    });
    main.append(
      h("section", { class: "card", "aria-labelledby": "guide-h" },
        h("h2", { id: "guide-h" }, "Guide the probe in the 3D view"),
        h("p", {}, "Drag the handle at the probe: the simulated arm follows in teach mode, pressing with the force set in the scene's panel. Use the panel's ",
          h("em", {}, "Start recording"), " and ", h("em", {}, "Stop and save"), "; saved demonstrations appear below."),
        teachScene),
    );
    refresh = setInterval(loadDemos, 2000);
  }
  main.append(record, h("section", { "aria-labelledby": "demos-h" }, h("h2", { id: "demos-h" }, "Recorded"), list), fit);
  await loadDemos();
  return () => {
    clearTimeout(timer);
    if (refresh) clearInterval(refresh);
  };
}
