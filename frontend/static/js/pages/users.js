// Users (admin only): who may do what — clinicians run and sign scans, technicians teach and manage robots and
// presets, integration accounts are for hospital systems over the REST API. An admin adds users, changes a role,
// sets a new password and (de)activates an account; each change is in the audit trail.

import { ApiError, get, patch, post, session } from "../api.js";
import { announce, clearErrors, confirmDialog, field, fmtDateTime, h, pageTitle, showApiError, table } from "../ui.js";

const ROLES = [["clinician", "clinician"], ["technician", "technician"], ["admin", "admin"], ["integration", "integration (hospital system)"]];
const MIN_PASSWORD = 10;

let dialogSeq = 0;

/** A modal asking for a new password (twice). Resolves to the password, or null when cancelled. */
function passwordDialog(user) {
  const titleId = `pw-title-${++dialogSeq}`;
  const first = field({ label: "New password", name: "password", type: "password", minlength: MIN_PASSWORD, autocomplete: "new-password", help: `At least ${MIN_PASSWORD} characters` });
  const again = field({ label: "Repeat the new password", name: "again", type: "password", autocomplete: "new-password" });
  const error = h("p", { class: "form-error", role: "alert" });
  const form = h("form", { method: "dialog" },
    h("h2", { id: titleId }, `New password for ${user.username}`),
    h("p", {}, "Give it to the person in a safe way; they sign in with it from now on."),
    first, again, error,
    h("div", { class: "actions" },
      h("button", { type: "submit", class: "primary", value: "ok" }, "Set password"),
      h("button", { type: "submit", value: "cancel", formnovalidate: true }, "Cancel")));
  const dialog = h("dialog", { class: "confirm", "aria-labelledby": titleId }, form);
  document.body.append(dialog);
  form.addEventListener("submit", (event) => {
    if (event.submitter && event.submitter.value === "cancel") return;
    const a = first.input.value, b = again.input.value;
    if (a.length < MIN_PASSWORD) error.textContent = `The password needs at least ${MIN_PASSWORD} characters.`;
    else if (a !== b) error.textContent = "The two passwords differ.";
    else return;
    event.preventDefault();
  });
  return new Promise((resolve) => {
    dialog.addEventListener("close", () => {
      resolve(dialog.returnValue === "ok" ? first.input.value : null);
      dialog.remove();
    }, { once: true });
    dialog.showModal();
    first.input.focus();
  });
}

export async function render(main) {
  const list = h("div", { id: "user-list" });
  const me = (session.load() || {}).username;

  async function change(user, body, what) {
    try {
      await patch(`/users/${user.id}`, body);
      announce(`${what} for ${user.username}`);
    } catch (error) {
      announce(error instanceof ApiError ? error.message : String(error), "error");
    }
    await load();
  }

  function roleCell(u) {
    const select = h("select", { "aria-label": `Role of ${u.username}`, disabled: u.username === me, dataset: { user: u.username } },
      ROLES.map(([value, text]) => h("option", { value }, text)));
    select.value = u.role;
    select.addEventListener("change", async () => {
      const next = select.value;
      const { ok } = await confirmDialog({
        title: `Change the role of ${u.username}?`,
        text: `From ${u.role} to ${next}. It applies from their next request.`,
        confirmLabel: "Change role",
      });
      if (ok) await change(u, { role: next }, `Role changed to ${next}`);
      else select.value = u.role;
    });
    return select;
  }

  async function load() {
    const users = await get("/users?limit=200");
    list.replaceChildren(table("Users", [
      { label: "User", cell: (u) => u.username },
      { label: "Name", cell: (u) => u.full_name },
      { label: "Role", cell: roleCell },
      { label: "Active", cell: (u) => h("button", { type: "button", class: "link", "aria-label": `${u.is_active ? "Deactivate" : "Activate"} ${u.username}`, onclick: () => change(u, { is_active: !u.is_active }, u.is_active ? "Deactivated" : "Activated") }, u.is_active ? "yes (deactivate)" : "no (activate)") },
      { label: "Password", cell: (u) => h("button", { type: "button", class: "link", "aria-label": `Set a new password for ${u.username}`, onclick: async () => { const password = await passwordDialog(u); if (password) await change(u, { password }, "New password set"); } }, "set new") },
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
      field({ label: "Role", name: "role", options: ROLES, value: "clinician" }),
      field({ label: "Initial password", name: "password", type: "password", required: true, minlength: MIN_PASSWORD, autocomplete: "new-password", help: `At least ${MIN_PASSWORD} characters` })),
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
  main.append(pageTitle("Users"), h("p", {}, "Every change here is in the ", h("a", { href: "/audit?resource=user" }, "audit trail"), "."), list, form);
  await load();
}
