// Small DOM helpers: element builder, labelled form fields with inline errors, the status line, formatting.

/** h("button", {class: "primary", onclick}, "Start") — attributes starting with "on" become listeners. */
export function h(tag, attrs = {}, ...children) {
  const el = document.createElement(tag);
  for (const [key, value] of Object.entries(attrs || {})) {
    if (value === undefined || value === null || value === false) continue;
    if (key.startsWith("on") && typeof value === "function") el.addEventListener(key.slice(2), value);
    else if (key === "class") el.className = value;
    else if (key === "dataset") Object.assign(el.dataset, value);
    else if (value === true) el.setAttribute(key, "");
    else el.setAttribute(key, String(value));
  }
  for (const child of children.flat(Infinity)) {
    if (child === null || child === undefined || child === false) continue;
    el.append(child instanceof Node ? child : document.createTextNode(String(child)));
  }
  return el;
}

let fieldSeq = 0;

/**
 * A labelled input with a help line and an error line wired with aria-describedby.
 * @param {{label: string, name: string, type?: string, value?: string | number, help?: string,
 *   options?: Array<Array<string>> | null, [attribute: string]: any}} spec
 */
export function field({ label, name, type = "text", value = "", help = "", options = null, ...attrs }) {
  const id = `f-${name}-${++fieldSeq}`;
  const helpId = `${id}-help`;
  const errorId = `${id}-error`;
  let input;
  if (options) {
    input = h("select", { id, name, ...attrs }, options.map(([v, text]) => h("option", { value: v }, text)));
    input.value = value;
  } else if (type === "textarea") {
    input = h("textarea", { id, name, ...attrs });
    input.value = String(value);
  } else {
    input = h("input", { id, name, type, value, ...attrs });
  }
  input.setAttribute("aria-describedby", `${helpId} ${errorId}`);
  const wrapper = h(
    "div",
    { class: "field", dataset: { field: name } },
    h("label", { for: id }, label),
    input,
    h("div", { class: "help", id: helpId }, help),
    h("div", { class: "error", id: errorId, role: "alert" }),
  );
  wrapper.input = input;
  return wrapper;
}

export function setFieldError(form, name, message) {
  const wrapper = form.querySelector(`[data-field="${name}"]`);
  if (!wrapper) return false;
  wrapper.querySelector(".error").textContent = message || "";
  const input = wrapper.querySelector("input, select, textarea");
  if (message) input.setAttribute("aria-invalid", "true");
  else input.removeAttribute("aria-invalid");
  return true;
}

export function clearErrors(form) {
  for (const el of form.querySelectorAll(".field .error")) el.textContent = "";
  for (const el of form.querySelectorAll("[aria-invalid]")) el.removeAttribute("aria-invalid");
  const general = form.querySelector(".form-error");
  if (general) general.textContent = "";
}

/** Put an ApiError's messages next to the fields they name; the rest goes to the form's general error line. */
export function showApiError(form, error) {
  let shown = false;
  for (const [name, message] of Object.entries(error.fields || {})) shown = setFieldError(form, name, message) || shown;
  const general = form.querySelector(".form-error");
  if (general && (!shown || !Object.keys(error.fields || {}).length)) general.textContent = error.message;
  else if (!general && !shown) announce(error.message, "error");
}

/**
 * Say something in the status line (read out by screen readers). It is cleared on the next navigation, unless
 * `keep` is set: then it survives that one navigation (e.g. "your session ended", said just before the login page).
 * @param {string} message
 * @param {"info" | "error"} [kind]
 * @param {{keep?: boolean}} [options]
 */
export function announce(message, kind = "info", { keep = false } = {}) {
  const status = document.getElementById("status");
  status.className = `status ${kind}`;
  status.textContent = message;
  if (keep) status.dataset.keep = "true";
  else delete status.dataset.keep;
  if (kind !== "error") setTimeout(() => status.textContent === message && (status.textContent = ""), 6000);
}

/** A new page: what was said about the previous one no longer applies (see `announce`). */
export function clearAnnouncement() {
  const status = document.getElementById("status");
  if (!status) return;
  if (status.dataset.keep) {
    delete status.dataset.keep;
    return;
  }
  status.textContent = "";
  status.className = "status";
}

/** A number with `digits` significant digits, as the safety layer states it ("0.01514", "25", "0.015"). */
export function fmtSig(value, digits = 4, unit = "") {
  if (value === null || value === undefined || !Number.isFinite(Number(value))) return "—";
  const text = String(Number(Number(value).toPrecision(digits)));
  return unit ? `${text} ${unit}` : text;
}

export function reviewBadge(status) {
  const label = { none: "—", preliminary: "preliminary", final: "signed", amended: "amended" }[status] || status;
  return h("span", { class: `badge review-${status}` }, label);
}

export function fmtDate(iso) {
  if (!iso) return "—";
  const d = new Date(iso);
  return d.toLocaleDateString("en-GB", { year: "numeric", month: "short", day: "2-digit" });
}

export function fmtDateTime(iso) {
  if (!iso) return "—";
  const d = new Date(iso);
  return d.toLocaleString("en-GB", { year: "numeric", month: "short", day: "2-digit", hour: "2-digit", minute: "2-digit" });
}

export function fmt(value, digits = 1, unit = "") {
  if (value === null || value === undefined || Number.isNaN(value)) return "—";
  return `${Number(value).toFixed(digits)}${unit ? " " + unit : ""}`;
}

export function stateBadge(state) {
  return h("span", { class: `badge state-${state}` }, state);
}

export function pageTitle(text) {
  document.title = `${text} · SonoSpine`;
  return h("h1", {}, text);
}

/** A <table> with a caption (for screen readers) from column specs [{label, cell: row => node}]. */
export function table(caption, columns, rows, empty = "Nothing yet.") {
  if (!rows.length) return h("p", { class: "empty" }, empty);
  return h(
    "table",
    {},
    h("caption", { class: "visually-hidden" }, caption),
    h("thead", {}, h("tr", {}, columns.map((c) => h("th", { scope: "col" }, c.label)))),
    h("tbody", {}, rows.map((row) => h("tr", {}, columns.map((c) => h("td", {}, c.cell(row)))))),
  );
}

/**
 * A modal confirmation (<dialog>: focus stays inside, Esc cancels). Resolves to {ok, note}; `note` is the text of
 * the optional note field when `noteLabel` is given.
 */
export function confirmDialog({ title, text, confirmLabel, noteLabel = null, danger = false }) {
  const titleId = `dlg-title-${++fieldSeq}`;
  const note = noteLabel ? field({ label: noteLabel, name: "note", maxlength: "500" }) : null;
  const confirm = h("button", { type: "submit", class: danger ? "danger" : "primary", value: "ok" }, confirmLabel);
  const cancel = h("button", { type: "submit", value: "cancel", formnovalidate: true }, "Cancel");
  const dialog = h(
    "dialog",
    { class: "confirm", "aria-labelledby": titleId },
    h("form", { method: "dialog" },
      h("h2", { id: titleId }, title),
      (Array.isArray(text) ? text : [text]).map((t) => h("p", {}, t)),
      note,
      h("div", { class: "actions" }, confirm, cancel)),
  );
  document.body.append(dialog);
  return new Promise((resolve) => {
    dialog.addEventListener("close", () => {
      const ok = dialog.returnValue === "ok";
      resolve({ ok, note: ok && note ? note.input.value.trim() : "" });
      dialog.remove();
    }, { once: true });
    dialog.showModal();
    (note ? note.input : cancel).focus();
  });
}

/** One line for a robot's latched stop (RobotPublic.stop_latched): when, which scan, why. */
export function stopSummary(latch) {
  const scan = latch.scan_id ? ` (scan #${latch.scan_id})` : "";
  return `Stopped since ${fmtDateTime(latch.at)}${scan}: ${latch.reason}`;
}
