// Force presets: BMI range → target force. Edited in place; problems (order, overlap, ceiling) shown inline.

import { api, get, patch, post, session } from "../api.js";
import { announce, clearErrors, h, pageTitle, setFieldError, showApiError } from "../ui.js";

const HARD_CEILING_N = 30; // the safety layer's hard limit; the server may hold a lower ceiling and says so

export function checkPreset(p) {
  const errors = {};
  if (!String(p.name || "").trim()) errors.name = "Required";
  const lo = Number(p.bmi_min), hi = Number(p.bmi_max), f = Number(p.target_force_n);
  if (p.bmi_min === "" || !(lo >= 0 && lo <= 100)) errors.bmi_min = "0–100 kg/m²";
  if (p.bmi_max === "" || !(hi >= 0 && hi <= 100)) errors.bmi_max = "0–100 kg/m²";
  if (!errors.bmi_min && !errors.bmi_max && lo >= hi) errors.bmi_max = `Must be above the lower bound (${lo})`;
  if (p.target_force_n === "" || !(f > 0 && f <= HARD_CEILING_N)) errors.target_force_n = `Above 0, at most ${HARD_CEILING_N} N`;
  return errors;
}

function input(name, value, label, attrs = {}) {
  const id = `${name}-${attrs.row}`;
  delete attrs.row;
  return h("div", { class: "field", dataset: { field: name } },
    h("label", { for: id, class: "visually-hidden" }, label),
    h("input", { id, name, value, "aria-describedby": `${id}-error`, ...attrs }),
    h("div", { class: "error", id: `${id}-error`, role: "alert" }));
}

function presetForm(preset, { onSaved, onDelete, editable }) {
  const row = preset ? preset.id : "new";
  const what = preset ? `preset ${preset.name}` : "new preset";
  const form = h(
    "form",
    { class: "preset-row", novalidate: true, "aria-label": what },
    input("name", preset?.name ?? "", `Name of ${what}`, { row, required: true, disabled: !editable }),
    input("bmi_min", preset?.bmi_min ?? "", `Lowest BMI of ${what} (kg/m², inclusive)`, { row, type: "number", step: "0.1", disabled: !editable }),
    input("bmi_max", preset?.bmi_max ?? "", `Highest BMI of ${what} (kg/m², exclusive)`, { row, type: "number", step: "0.1", disabled: !editable }),
    input("target_force_n", preset?.target_force_n ?? "", `Target force of ${what} (N)`, { row, type: "number", step: "0.5", disabled: !editable }),
    h("div", { class: "row-actions" },
      editable ? h("button", { type: "submit", class: preset ? "" : "primary" }, preset ? "Save" : "Add preset") : null,
      editable && preset ? h("button", { type: "button", class: "danger", onclick: () => onDelete(preset), "aria-label": `Delete ${what}` }, "Delete") : null),
    h("p", { class: "form-error", role: "alert" }),
  );
  const check = () => {
    const data = Object.fromEntries(new FormData(form));
    const errors = checkPreset(data);
    for (const name of ["name", "bmi_min", "bmi_max", "target_force_n"]) setFieldError(form, name, errors[name]);
    return { data, errors };
  };
  form.addEventListener("input", check);
  form.addEventListener("submit", async (event) => {
    event.preventDefault();
    clearErrors(form);
    const { data, errors } = check();
    if (Object.keys(errors).length) return;
    const body = { name: data.name, bmi_min: Number(data.bmi_min), bmi_max: Number(data.bmi_max), target_force_n: Number(data.target_force_n) };
    try {
      const saved = preset ? await patch(`/presets/${preset.id}`, body) : await post("/presets", body);
      announce(`Preset ${saved.name} saved`);
      onSaved();
    } catch (error) {
      showApiError(form, error);
    }
  });
  return form;
}

export async function render(main) {
  const role = session.load().role;
  const editable = role === "admin" || role === "technician";
  const list = h("div", { id: "preset-list" });
  main.append(
    pageTitle("Force presets"),
    h("p", {}, "Each preset maps a BMI range to the contact force a scan proposes. Ranges include their lower bound, exclude the upper one, and must not overlap."),
    h("div", { class: "preset-head", "aria-hidden": "true" }, h("span", {}, "Name"), h("span", {}, "BMI from (kg/m²)"), h("span", {}, "BMI to (kg/m²)"), h("span", {}, "Force (N)"), h("span", {})),
    list,
  );
  async function load() {
    const presets = await get("/presets?limit=100");
    const rows = presets.items.sort((a, b) => a.bmi_min - b.bmi_min);
    const remove = async (preset) => {
      await api("DELETE", `/presets/${preset.id}`);
      announce(`Preset ${preset.name} deleted`);
      load();
    };
    list.replaceChildren(
      ...rows.map((p) => presetForm(p, { onSaved: load, onDelete: remove, editable })),
      editable ? h("h2", {}, "New preset") : null,
      editable ? presetForm(null, { onSaved: load, onDelete: remove, editable }) : null,
    );
  }
  await load();
}
