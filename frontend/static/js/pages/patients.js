// Clinician work list: patients with search by MRN or name.

import { get } from "../api.js";
import { fmt, fmtDate, h, pageTitle, table } from "../ui.js";

export async function render(main, _match, params) {
  const results = h("div", { id: "patient-results", "aria-live": "polite" });
  const search = h("input", {
    id: "patient-search",
    type: "search",
    name: "q",
    value: params.q || "",
    autocomplete: "off",
    "aria-describedby": "patient-search-help",
  });
  main.append(
    h("div", { class: "page-head" }, pageTitle("Patients"), h("a", { class: "button primary", href: "/patients/new" }, "New patient")),
    h(
      "form",
      { role: "search", class: "search", onsubmit: (e) => e.preventDefault() },
      h("label", { for: "patient-search" }, "Search patients"),
      search,
      h("span", { id: "patient-search-help", class: "help" }, "Part of the MRN or the name"),
    ),
    results,
  );
  let controller = null;
  async function load() {
    if (controller) controller.abort();
    controller = new AbortController();
    const q = search.value.trim();
    const url = new URL(location.href);
    if (q) url.searchParams.set("q", q);
    else url.searchParams.delete("q");
    history.replaceState(null, "", url.pathname + url.search);
    let page;
    try {
      page = await get(`/patients?limit=100${q ? `&q=${encodeURIComponent(q)}` : ""}`, { signal: controller.signal });
    } catch (error) {
      if (error.name === "AbortError") return;
      throw error;
    }
    results.replaceChildren(
      table(
        "Patients",
        [
          { label: "MRN", cell: (p) => h("a", { href: `/patients/${p.id}` }, p.mrn) },
          { label: "Name", cell: (p) => `${p.family_name}, ${p.given_name}` },
          { label: "Born", cell: (p) => fmtDate(p.birth_date) },
          { label: "Sex", cell: (p) => p.sex },
          { label: "BMI", cell: (p) => fmt(p.bmi, 1) },
        ],
        page.items,
        q ? `No patient matches “${q}”.` : "No patients yet.",
      ),
      page.total > page.items.length ? h("p", { class: "help" }, `Showing ${page.items.length} of ${page.total}; refine the search.`) : "",
    );
  }
  let timer = null;
  search.addEventListener("input", () => {
    clearTimeout(timer);
    timer = setTimeout(load, 200);
  });
  await load();
  return () => {
    clearTimeout(timer);
    if (controller) controller.abort();
  };
}
