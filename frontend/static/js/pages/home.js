// The start page: each role goes to its own work list.

import { session } from "../api.js";
import { navigate } from "../main.js";
import { h, pageTitle } from "../ui.js";

const START = { admin: "/patients", clinician: "/worklist", technician: "/robots" };

export async function render(main) {
  const s = session.load();
  if (START[s.role]) {
    navigate(START[s.role], { replace: true });
    return;
  }
  main.append(
    pageTitle("SonoSpine"),
    h("p", {}, "This account is for hospital systems: it uses the REST API (", h("a", { href: "/docs" }, "API documentation"), ")."),
  );
}
