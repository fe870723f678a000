// Users (admin only): who may do what — clinicians run scans, technicians teach and manage robots and presets,
// integration accounts are for hospital systems over the REST API.

import { get, patch, post } from "../api.js";
import { announce, clearErrors, field, fmtDateTime, h, pageTitle, showApiError, table } from "../ui.js";

export async function render(main) {
  const list = h("div", { id: "user-list" });
  async function load() {
    const users = await get("/users?limit=200");
    list.replaceChildren(table("Users", [
      { label: "User", cell: (u) => u.username },
      { label: "Name", cell: (u) => u.full_name },
      { label: "Role", cell: (u) => u.role },
      { label: "Active", cell: (u) => h("button", { type: "button", class: "link", "aria-label": `${u.is_active ? "Deactivate" : "Activate"} ${u.username}`, onclick: async () => { await patch(`/users/${u.id}`, { is_active: !u.is_active }); load(); } }, u.is_active ? "yes (deactivate)" : "no (activate)") },
      { label: "Since", cell: (u) => fmtDateTime(u.created_at) },
    ], users.items));
  }
  const form = h(
    "form",
    { class: "card", novalidate: true, "aria-labelledby": "add-user-h" },
    h("h2", { id: "add-user-h" }, "Add a user"),
    h("div", { class: "grid2" },
      field({ label: "User name", name: "username", required: true, autocomplete: "off" }),
      field({ label: "Full name", name: "full_name", required: true }),
      field({ label: "Role", name: "role", options: [["clinician", "clinician"], ["technician", "technician"], ["admin", "admin"], ["integration", "integration (hospital system)"]], value: "clinician" }),
      field({ label: "Initial password", name: "password", type: "password", required: true, minlength: 10, autocomplete: "new-password", help: "At least 10 characters" })),
    h("p", { class: "form-error", role: "alert" }),
    h("button", { type: "submit", class: "primary" }, "Add user"),
  );
  form.addEventListener("submit", async (event) => {
    event.preventDefault();
    clearErrors(form);
    try {
      const user = await post("/users", Object.fromEntries(new FormData(form)));
      form.reset();
      announce(`User ${user.username} added`);
      load();
    } catch (error) {
      showApiError(form, error);
    }
  });
  main.append(pageTitle("Users"), list, form);
  await load();
}
