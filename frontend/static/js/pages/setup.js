// First start: create the first admin with the setup token `sonospine serve` printed (there is no default password).

import { get, post, signIn } from "../api.js";
import { navigate } from "../main.js";
import { clearErrors, field, h, pageTitle, setFieldError, showApiError } from "../ui.js";

export async function render(main, _match, params) {
  const status = await get("/setup");
  main.append(pageTitle("Set up SonoSpine"));
  if (!status.needs_admin) {
    main.append(h("p", {}, "SonoSpine is set up. ", h("a", { href: "/login" }, "Sign in")));
    return;
  }
  const form = h(
    "form",
    { class: "card narrow", novalidate: true },
    h("p", {}, "No users yet. Create the first administrator. The setup token is printed by ",
      h("code", {}, "sonospine serve"), " when it starts."),
    field({ label: "Setup token", name: "setup_token", value: params.token || "", required: true, autocomplete: "off" }),
    field({ label: "User name", name: "username", required: true, autocomplete: "username",
      help: "3–64 letters, digits or . _ @ -", pattern: "[A-Za-z0-9_.@-]{3,64}" }),
    field({ label: "Full name", name: "full_name", value: "Administrator", autocomplete: "name" }),
    field({ label: "Password", name: "password", type: "password", required: true, autocomplete: "new-password", minlength: 10,
      help: "At least 10 characters" }),
    field({ label: "Repeat password", name: "password2", type: "password", required: true, autocomplete: "new-password" }),
    h("p", { class: "form-error", role: "alert" }),
    h("button", { type: "submit", class: "primary" }, "Create administrator"),
  );
  form.addEventListener("submit", async (event) => {
    event.preventDefault();
    clearErrors(form);
    const data = Object.fromEntries(new FormData(form));
    if (data.password !== data.password2) {
      setFieldError(form, "password2", "The two passwords differ");
      return;
    }
    delete data.password2;
    try {
      await post("/setup/admin", data);
      await signIn(data.username, data.password);
    } catch (error) {
      showApiError(form, error);
      return;
    }
    navigate("/", { replace: true });
  });
  main.append(form);
}
