// New patient: demographics with inline validation; BMI is computed from height and weight, never typed in.

import { post } from "../api.js";
import { navigate } from "../main.js";
import { clearErrors, field, h, pageTitle, setFieldError, showApiError } from "../ui.js";

// The backend's physiological limits (backend/schemas/patients.py); the server checks them again.
const HEIGHT_CM = [40, 250], WEIGHT_KG = [2, 400], BMI = [10, 70];

export function checkDemographics(data) {
  const errors = {};
  if (!/^[A-Za-z0-9][A-Za-z0-9._/-]{0,63}$/.test(data.mrn || "")) errors.mrn = "Letters, digits and . _ / - (up to 64), starting with a letter or digit";
  if (!(data.family_name || "").trim()) errors.family_name = "Required";
  if (!(data.given_name || "").trim()) errors.given_name = "Required";
  const birth = data.birth_date ? new Date(data.birth_date) : null;
  if (!birth || Number.isNaN(birth.getTime())) errors.birth_date = "Required";
  else if (birth > new Date() || birth < new Date("1900-01-01")) errors.birth_date = "Must lie between 1900-01-01 and today";
  const height = Number(data.height_cm), weight = Number(data.weight_kg);
  if (!data.height_cm || !(height >= HEIGHT_CM[0] && height <= HEIGHT_CM[1])) errors.height_cm = `${HEIGHT_CM[0]}–${HEIGHT_CM[1]} cm`;
  if (!data.weight_kg || !(weight >= WEIGHT_KG[0] && weight <= WEIGHT_KG[1])) errors.weight_kg = `${WEIGHT_KG[0]}–${WEIGHT_KG[1]} kg`;
  const bmi = height > 0 && weight > 0 ? weight / (height / 100) ** 2 : null;
  if (bmi !== null && !errors.height_cm && !errors.weight_kg && !(bmi >= BMI[0] && bmi <= BMI[1]))
    errors.weight_kg = `BMI ${bmi.toFixed(1)} is outside ${BMI[0]}–${BMI[1]} kg/m²; check height and weight`;
  return { errors, bmi };
}

export async function render(main) {
  const bmiOut = h("output", { id: "bmi", for: "", "aria-live": "polite" }, "—");
  const form = h(
    "form",
    { class: "card", novalidate: true },
    h("div", { class: "grid2" },
      field({ label: "MRN", name: "mrn", required: true, autocomplete: "off" }),
      field({ label: "Sex", name: "sex", options: [["female", "female"], ["male", "male"], ["other", "other"], ["unknown", "unknown"]], value: "female" }),
      field({ label: "Family name", name: "family_name", required: true, autocomplete: "off" }),
      field({ label: "Given name", name: "given_name", required: true, autocomplete: "off" }),
      field({ label: "Birth date", name: "birth_date", type: "date", required: true }),
      h("div", {}),
      field({ label: "Height (cm)", name: "height_cm", type: "number", step: "0.1", min: HEIGHT_CM[0], max: HEIGHT_CM[1], required: true, inputmode: "decimal" }),
      field({ label: "Weight (kg)", name: "weight_kg", type: "number", step: "0.1", min: WEIGHT_KG[0], max: WEIGHT_KG[1], required: true, inputmode: "decimal" }),
    ),
    h("p", {}, "BMI: ", bmiOut, " kg/m² (from height and weight)"),
    h("p", { class: "form-error", role: "alert" }),
    h("div", { class: "actions" },
      h("button", { type: "submit", class: "primary" }, "Create patient"),
      h("a", { href: "/patients", class: "button" }, "Cancel")),
  );
  const touched = new Set();
  function validate(showAll) {
    const data = Object.fromEntries(new FormData(form));
    const { errors, bmi } = checkDemographics(data);
    bmiOut.textContent = bmi ? bmi.toFixed(1) : "—";
    for (const name of ["mrn", "family_name", "given_name", "birth_date", "height_cm", "weight_kg"])
      setFieldError(form, name, showAll || touched.has(name) ? errors[name] : "");
    return { data, errors };
  }
  form.addEventListener("input", (e) => e.target.name && touched.add(e.target.name) && validate(false));
  form.addEventListener("focusout", (e) => e.target.name && (touched.add(e.target.name), validate(false)));
  form.addEventListener("submit", async (event) => {
    event.preventDefault();
    clearErrors(form);
    const { data, errors } = validate(true);
    if (Object.keys(errors).length) {
      form.querySelector("[aria-invalid]")?.focus();
      return;
    }
    try {
      const patient = await post("/patients", { ...data, height_cm: Number(data.height_cm), weight_kg: Number(data.weight_kg) });
      navigate(`/patients/${patient.id}`);
    } catch (error) {
      showApiError(form, error);
    }
  });
  main.append(h("p", { class: "crumbs" }, h("a", { href: "/patients" }, "Patients")), pageTitle("New patient"), form);
}
