// The clinic's worklist: today's (or recent) scans with their state, patient, robot, operator and review, filtered
// by period, state, review and robot, and searched by MRN or name. The filters live in the URL (a shared link shows
// the same list); the server refuses a filter it does not know, and the page shows why.

import { get } from "../api.js";
import { field, fmt, fmtDateTime, h, pageTitle, reviewBadge, stateBadge, table } from "../ui.js";

const PERIODS = [
  ["today", "Today"],
  ["7d", "Last 7 days"],
  ["30d", "Last 30 days"],
  ["all", "All"],
];
const STATES = [["", "any state"], ["queued", "queued"], ["running", "running"], ["stopping", "stopping"], ["done", "done"], ["aborted", "aborted"]];
const REVIEWS = [["", "any review"], ["preliminary", "to sign (preliminary)"], ["final", "signed"], ["amended", "amended"], ["none", "nothing to review"]];
const FILTER_NAMES = ["period", "state", "review", "robot_id", "q"];

/** Local midnight `daysBack` days ago, as an ISO instant (the clinic's day, not UTC's). */
function startOfDay(daysBack) {
  const d = new Date();
  d.setHours(0, 0, 0, 0);
  d.setDate(d.getDate() - daysBack);
  return d.toISOString();
}

/** The API query for the page's filters. @param {Record<string, string>} f */
export function worklistQuery(f) {
  const query = new URLSearchParams({ limit: "200" });
  const back = { today: 0, "7d": 6, "30d": 29 }[f.period || "today"];
  if (back !== undefined) query.set("since", startOfDay(back));
  for (const name of ["state", "review", "robot_id", "q"]) if (f[name]) query.set(name, f[name]);
  // Anything else in the page's URL goes to the server as it is, which says if it does not know it.
  for (const [name, value] of Object.entries(f)) if (!FILTER_NAMES.includes(name)) query.set(name, value);
  return query;
}

function scanLink(item) {
  const live = item.state === "running" || item.state === "stopping";
  return h("a", { href: live ? `/scans/${item.scan_id}/live` : `/scans/${item.scan_id}` }, `#${item.scan_id}`);
}

function reviewCell(review) {
  if (!review.reviewer) return reviewBadge(review.status);
  return [reviewBadge(review.status), ` ${review.reviewer_name || review.reviewer}, ${fmtDateTime(review.signed_at)}`];
}

export async function render(main, _match, params) {
  const robots = await get("/robots?limit=100").catch(() => ({ items: [] }));
  const filters = { period: params.period || "today", ...params };
  const form = h("form", { class: "card filters", role: "search", "aria-label": "Worklist filters", onsubmit: (e) => e.preventDefault() },
    h("div", { class: "grid4" },
      field({ label: "Period", name: "period", options: PERIODS, value: filters.period }),
      field({ label: "State", name: "state", options: STATES, value: filters.state || "" }),
      field({ label: "Review", name: "review", options: REVIEWS, value: filters.review || "" }),
      field({ label: "Robot", name: "robot_id", options: [["", "any robot"], ...robots.items.map((r) => [String(r.id), r.name])], value: filters.robot_id || "" }),
      field({ label: "Patient", name: "q", type: "search", value: filters.q || "", autocomplete: "off", help: "Part of the MRN or the name" })),
    h("p", { class: "form-error", role: "alert", id: "worklist-error" }));
  const results = h("div", { id: "worklist-results", "aria-live": "polite" });
  main.append(
    h("div", { class: "page-head" }, pageTitle("Worklist"), h("a", { class: "button", href: "/patients" }, "All patients")),
    form,
    results,
  );

  let controller = null;
  async function load() {
    if (controller) controller.abort();
    controller = new AbortController();
    const data = Object.fromEntries(new FormData(form));
    const extra = Object.fromEntries(Object.entries(filters).filter(([k]) => !FILTER_NAMES.includes(k)));
    const shown = { ...extra, ...data };
    const url = new URLSearchParams(Object.entries(shown).filter(([, v]) => v));
    history.replaceState(null, "", `/worklist${url.toString() ? `?${url}` : ""}`);
    const error = form.querySelector(".form-error");
    error.textContent = "";
    let page;
    try {
      page = await get(`/worklist?${worklistQuery(shown)}`, { signal: controller.signal });
    } catch (e) {
      if (e.name === "AbortError") return;
      error.textContent = e.message;
      results.replaceChildren();
      return;
    }
    const toSign = page.items.filter((i) => i.review.status === "preliminary").length;
    results.replaceChildren(
      h("p", { id: "worklist-summary" }, `${page.total} scan(s)`, toSign ? ` · ${toSign} to sign` : ""),
      table("Scans", [
        { label: "Scan", cell: scanLink },
        { label: "Time", cell: (i) => fmtDateTime(i.started_at || i.created_at) },
        { label: "Patient", cell: (i) => h("a", { href: `/patients/${i.patient.id}` }, `${i.patient.family_name}, ${i.patient.given_name}`) },
        { label: "MRN", cell: (i) => i.patient.mrn },
        { label: "Robot", cell: (i) => i.robot.name },
        { label: "State", cell: (i) => stateBadge(i.state) },
        { label: "Review", cell: (i) => reviewCell(i.review) },
        { label: "Operator", cell: (i) => i.operator },
        { label: "Cobb estimate", cell: (i) => fmt(i.max_cobb_estimate_deg, 1, "°") },
      ], page.items, "No scan matches these filters."),
      page.total > page.items.length ? h("p", { class: "help" }, `Showing the newest ${page.items.length} of ${page.total}; narrow the filters.`) : "",
    );
  }
  let timer = null;
  form.addEventListener("input", () => {
    clearTimeout(timer);
    timer = setTimeout(load, 200);
  });
  await load();
  return () => {
    clearTimeout(timer);
    if (controller) controller.abort();
  };
}
