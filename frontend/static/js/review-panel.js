// Review and sign-off on the result page: the report is preliminary until a clinician signs it; a signed report is
// amended with a reason, which adds a version and keeps the old one. Only clinicians see the forms (the server
// refuses anyone else with 403, and audits it).

import { ApiError, get, post, session } from "./api.js";
import { announce, fmtDateTime, h, reviewBadge, table } from "./ui.js";

let seq = 0;

function textArea(label, name, { value = "", required = false, help = "" } = {}) {
  const id = `review-${name}-${++seq}`;
  const input = h("textarea", { id, name, rows: 3, maxlength: name === "reason" ? 1000 : 4000, required, "aria-describedby": `${id}-help ${id}-error` });
  input.value = value;
  return h("div", { class: "field", dataset: { field: name } },
    h("label", { for: id }, label), input,
    h("div", { class: "help", id: `${id}-help` }, help),
    h("div", { class: "error", id: `${id}-error`, role: "alert" }));
}

function statusText(review) {
  const c = review.current;
  if (review.status === "preliminary") return "Preliminary: measured automatically, not yet read and signed by a clinician.";
  if (review.status === "none") return review.why_not || "Nothing to sign yet.";
  const who = c.signed_by_name || c.signed_by;
  if (review.status === "final") return `Final: read and signed by ${who} on ${fmtDateTime(c.signed_at)}.`;
  return `Amended (version ${c.version}): signed by ${who} on ${fmtDateTime(c.signed_at)}. Reason: ${c.amendment_reason}`;
}

function versionsTable(review) {
  return table("Versions of this report", [
    { label: "Version", cell: (v) => String(v.version) },
    { label: "Status", cell: (v) => reviewBadge(v.status) },
    { label: "Signed by", cell: (v) => v.signed_by_name || v.signed_by },
    { label: "When", cell: (v) => fmtDateTime(v.signed_at) },
    { label: "Reading", cell: (v) => v.conclusion || "—" },
    { label: "Reason for the amendment", cell: (v) => v.amendment_reason || "—" },
  ], review.versions, "Not signed yet.");
}

function showError(form, error) {
  const fields = (error && error.fields) || {};
  for (const [name, message] of Object.entries(fields)) {
    const wrapper = form.querySelector(`[data-field="${name}"]`);
    if (wrapper) {
      wrapper.querySelector(".error").textContent = message;
      wrapper.querySelector("textarea").setAttribute("aria-invalid", "true");
    }
  }
  form.querySelector(".form-error").textContent = error.message || String(error);
}

/** The review section for `scanId`; calls `onChange` after a sign-off or amendment. */
export async function reviewPanel(scanId, onChange = () => {}) {
  const section = h("section", { class: "card review", id: "review", "aria-labelledby": "review-h" });
  async function draw() {
    const review = await get(`/scans/${scanId}/review`);
    const role = (session.load() || {}).role;
    section.className = `card review review-card-${review.status}`;
    section.replaceChildren(
      h("div", { class: "card-head" }, h("h2", { id: "review-h" }, "Review"), reviewBadge(review.status)),
      h("p", { id: "review-status" }, statusText(review)),
      review.current && review.current.conclusion ? h("p", { id: "review-conclusion" }, h("strong", {}, "Reading: "), review.current.conclusion) : null,
    );
    if (review.signable && role === "clinician") section.append(review.current ? amendForm(review) : signForm());
    else if (review.signable) section.append(h("p", { class: "help" }, "Only a clinician signs or amends a report."));
    if (review.versions.length) section.append(h("h3", {}, "Versions"), versionsTable(review));
  }

  function signForm() {
    const form = h("form", { id: "sign-form", novalidate: true },
      textArea("Reading (optional)", "conclusion", { help: "Your reading of the image and angles; it goes into the PDF and FHIR report" }),
      h("p", { class: "form-error", role: "alert" }),
      h("button", { type: "submit", class: "primary" }, "Sign report"));
    form.addEventListener("submit", async (event) => {
      event.preventDefault();
      try {
        await post(`/scans/${scanId}/review/sign`, { conclusion: form.elements.conclusion.value });
        announce("Report signed: it is final now");
        await draw();
        onChange();
      } catch (error) {
        showError(form, error instanceof ApiError ? error : new Error(String(error)));
      }
    });
    return form;
  }

  function amendForm(review) {
    const open = h("button", { type: "button", id: "amend-open" }, "Amend report");
    const form = h("form", { id: "amend-form", novalidate: true, hidden: true },
      textArea("Amended reading", "conclusion", { value: review.current.conclusion }),
      textArea("Reason for the amendment", "reason", { required: true, help: "Required: what changed and why. The signed version stays on record." }),
      h("p", { class: "form-error", role: "alert" }),
      h("div", { class: "actions" },
        h("button", { type: "submit", class: "primary" }, "Sign amendment"),
        h("button", { type: "button", onclick: () => { form.hidden = true; open.hidden = false; } }, "Cancel")));
    open.addEventListener("click", () => {
      open.hidden = true;
      form.hidden = false;
      form.elements.reason.focus();
    });
    form.addEventListener("submit", async (event) => {
      event.preventDefault();
      for (const el of form.querySelectorAll(".error")) el.textContent = "";
      try {
        await post(`/scans/${scanId}/review/amend`, { conclusion: form.elements.conclusion.value, reason: form.elements.reason.value });
        announce("Amendment signed: the report is amended, the earlier version is kept");
        await draw();
        onChange();
      } catch (error) {
        showError(form, error instanceof ApiError ? error : new Error(String(error)));
      }
    });
    return h("div", {}, open, form);
  }

  await draw();
  return section;
}
