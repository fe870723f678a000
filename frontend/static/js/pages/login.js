// Sign in (OAuth2 password flow). A fresh installation is sent to the first-admin setup instead.

import { get, signIn } from "../api.js";
import { navigate } from "../main.js";
import { clearErrors, field, h, pageTitle, showApiError } from "../ui.js";

export async function render(main, _match, params) {
  const status = await get("/setup");
  if (status.needs_admin) {
    navigate("/setup", { replace: true });
    return;
  }
  main.append(pageTitle("Sign in"));
  const form = h(
    "form",
    { class: "card narrow", novalidate: true },
    field({ label: "User name", name: "username", required: true, autocomplete: "username" }),
    field({ label: "Password", name: "password", type: "password", required: true, autocomplete: "current-password" }),
    h("p", { class: "form-error", role: "alert" }),
    h("button", { type: "submit", class: "primary" }, "Sign in"),
  );
  form.addEventListener("submit", async (event) => {
    event.preventDefault();
    clearErrors(form);
    const data = Object.fromEntries(new FormData(form));
    if (!data.username || !data.password) {
      form.querySelector(".form-error").textContent = "Enter your user name and password.";
      return;
    }
    try {
      await signIn(data.username, data.password);
    } catch (error) {
      showApiError(form, error);
      return;
    }
    const next = params.next && params.next.startsWith("/") && !params.next.startsWith("//") ? params.next : "/";
    if (next.startsWith("/docs")) location.assign(next); // the API documentation is a page of its own
    else navigate(next, { replace: true });
  });
  main.append(form);
  form.querySelector("input").focus();
}
