// The audit trail (admin): who did what, to which record, when, and whether it was refused — filtered by person,
// action, outcome and period. Refused requests (a role that may not, a sign-off without a reason...) are listed
// with the reason they were refused; nothing they asked for was changed.

import { get } from "../api.js";
import { field, fmtDateTime, h, pageTitle, table } from "../ui.js";

const ACTIONS = ["", "read", "create", "update", "start", "stop", "abort", "sign", "amend", "login", "login_failed", "refused", "acknowledge", "approve"];
const PAGE = 100;

function detailText(e) {
  const d = e.detail || {};
  if (e.outcome === "refused" && d.reason) return `${d.method || ""} ${d.path || ""} → ${d.status || ""}: ${d.reason}`.trim();
  const parts = Object.entries(d)
    .filter(([, v]) => v !== null && v !== undefined && v !== "")
    .map(([k, v]) => `${k}: ${typeof v === "object" ? JSON.stringify(v) : v}`);
  return parts.join("; ").slice(0, 300) || "—";
}

/** The API query for the page's filters (dates are the clinic's local days: from 00:00 to the next 00:00). */
export function auditQuery(data, offset) {
  const query = new URLSearchParams({ limit: String(PAGE), offset: String(offset) });
  if (data.who) query.set("who", data.who);
  if (data.action) query.set("action", data.action);
  if (data.outcome) query.set("outcome", data.outcome);
  if (data.resource) query.set("resource", data.resource);
  if (data.from) query.set("since", new Date(`${data.from}T00:00`).toISOString());
  if (data.to) {
    const end = new Date(`${data.to}T00:00`);
    end.setDate(end.getDate() + 1);
    query.set("until", end.toISOString());
  }
  return query;
}

export async function render(main, _match, params) {
  const form = h("form", { class: "card filters", role: "search", "aria-label": "Audit filters", onsubmit: (e) => e.preventDefault() },
    h("div", { class: "grid4" },
      field({ label: "Who", name: "who", type: "search", value: params.who || "", autocomplete: "off", help: "Part of the user name" }),
      field({ label: "Action", name: "action", options: ACTIONS.map((a) => [a, a || "any action"]), value: params.action || "" }),
      field({ label: "Outcome", name: "outcome", options: [["", "any outcome"], ["ok", "ok"], ["refused", "refused"]], value: params.outcome || "" }),
      field({ label: "Record type", name: "resource", value: params.resource || "", autocomplete: "off", help: "e.g. patient, scan, scan_review, user" }),
      field({ label: "From", name: "from", type: "date", value: params.from || "" }),
      field({ label: "To", name: "to", type: "date", value: params.to || "", help: "Inclusive" })),
    h("p", { class: "form-error", role: "alert" }));
  const results = h("div", { id: "audit-results", "aria-live": "polite" });
  main.append(pageTitle("Audit trail"), form, results);
  let offset = 0;

  async function load() {
    const data = Object.fromEntries(new FormData(form));
    const shown = new URLSearchParams(/** @type {string[][]} */ (Object.entries(data).filter(([, v]) => v)));
    history.replaceState(null, "", `/audit${shown.toString() ? `?${shown}` : ""}`);
    form.querySelector(".form-error").textContent = "";
    let page;
    try {
      page = await get(`/audit?${auditQuery(data, offset)}`);
    } catch (error) {
      form.querySelector(".form-error").textContent = error.message;
      return;
    }
    const older = h("button", { type: "button", disabled: offset + PAGE >= page.total, onclick: () => { offset += PAGE; load(); } }, "Older");
    const newer = h("button", { type: "button", disabled: offset === 0, onclick: () => { offset = Math.max(0, offset - PAGE); load(); } }, "Newer");
    results.replaceChildren(
      h("p", { id: "audit-summary" }, `${page.total} entr${page.total === 1 ? "y" : "ies"}`, page.total ? `, showing ${offset + 1}–${offset + page.items.length}` : ""),
      table("Audit entries, newest first", [
        { label: "When", cell: (e) => fmtDateTime(e.at) },
        { label: "Who", cell: (e) => e.username },
        { label: "Action", cell: (e) => e.action },
        { label: "Record", cell: (e) => `${e.resource}${e.resource_id ? ` ${e.resource_id}` : ""}` },
        { label: "Outcome", cell: (e) => h("span", { class: `badge outcome-${e.outcome}` }, e.outcome) },
        { label: "Detail", cell: (e) => h("span", { class: "detail" }, detailText(e)) },
      ], page.items, "No entry matches these filters."),
      h("div", { class: "actions" }, newer, older),
    );
  }
  let timer = null;
  form.addEventListener("input", () => {
    clearTimeout(timer);
    offset = 0;
    timer = setTimeout(load, 250);
  });
  await load();
  return () => clearTimeout(timer);
}
