// The console's client-side router: real paths (served the same shell by the backend), one module per page.

import { onUnauthorized, session, signOut as endSession } from "./api.js";
import { announce, clearAnnouncement, h } from "./ui.js";

const A = "admin", C = "clinician", T = "technician";

// [pattern, page module, roles allowed (null: anyone, signed in or not)]
/** @type {Array<[RegExp, string, string[] | null]>} */
const ROUTES = [
  [/^\/setup$/, "setup", null],
  [/^\/login$/, "login", null],
  [/^\/$/, "home", [A, C, T, "integration"]],
  [/^\/worklist$/, "worklist", [A, C]],
  [/^\/patients$/, "patients", [A, C]],
  [/^\/patients\/new$/, "patient-new", [A, C]],
  [/^\/patients\/(\d+)$/, "patient", [A, C]],
  [/^\/scans\/new$/, "scan-new", [A, C]],
  [/^\/scans\/(\d+)\/live$/, "scan-live", [A, C]],
  [/^\/scans\/(\d+)$/, "scan-result", [A, C]],
  [/^\/robots$/, "robots", [A, C, T]],
  [/^\/presets$/, "presets", [A, C, T]],
  [/^\/demonstrations$/, "demonstrations", [A, T]],
  [/^\/demonstrations\/(\d+)$/, "session", [A, T]],
  [/^\/gain-models\/(\d+)$/, "gain-model", [A, C, T]],
  [/^\/users$/, "users", [A]],
  [/^\/audit$/, "audit", [A]],
];

const NAV = [
  ["/worklist", "Worklist", [A, C]],
  ["/patients", "Patients", [A, C]],
  ["/robots", "Robots", [A, C, T]],
  ["/presets", "Presets", [A, C, T]],
  ["/demonstrations", "Demonstrations", [A, T]],
  ["/users", "Users", [A]],
  ["/audit", "Audit", [A]],
];

let cleanup = null;

function renderChrome(current) {
  const nav = document.getElementById("nav");
  const account = document.getElementById("account");
  const s = session.load();
  nav.replaceChildren();
  account.replaceChildren();
  if (!s) return;
  const items = NAV.filter(([, , roles]) => roles.includes(s.role));
  nav.append(
    h(
      "ul",
      {},
      items.map(([href, label]) =>
        h("li", {}, h("a", { href, "aria-current": current.startsWith(href) ? "page" : null }, label)),
      ),
    ),
  );
  account.append(
    h("span", {}, `${s.full_name || s.username} (${s.role})`),
    h("button", { type: "button", class: "link", onclick: signOut }, "Sign out"),
  );
}

async function signOut() {
  await endSession();
  navigate("/login");
}

export function navigate(path, { replace = false } = {}) {
  if (replace) history.replaceState(null, "", path);
  else history.pushState(null, "", path);
  route();
}

let routeSeq = 0; // a newer navigation supersedes one whose page is still loading

async function route() {
  const seq = ++routeSeq;
  const path = location.pathname.replace(/\/+$/, "") || "/";
  const match = ROUTES.map(([re, page, roles]) => [path.match(re), page, roles]).find(([m]) => m);
  const main = document.getElementById("main");
  if (cleanup) {
    try {
      cleanup();
    } catch (e) {
      console.warn("page cleanup failed", e);
    }
    cleanup = null;
  }
  renderChrome(path);
  clearAnnouncement();
  if (!match) {
    main.replaceChildren(h("h1", {}, "Page not found"), h("p", {}, h("a", { href: "/" }, "Go to the start page")));
    return;
  }
  const [m, page, roles] = match;
  const s = session.load();
  if (roles && !s) {
    navigate(`/login?next=${encodeURIComponent(location.pathname + location.search)}`, { replace: true });
    return;
  }
  if (roles && !roles.includes(s.role)) {
    main.replaceChildren(h("h1", {}, "Not available"), h("p", {}, `The ${s.role} role can't open this page.`));
    return;
  }
  const module = await import(`./pages/${page}.js`);
  if (seq !== routeSeq) return;
  // Each page renders into its own element: one superseded while loading writes into a detached one.
  const view = h("div", { class: "view" });
  main.replaceChildren(view);
  const params = Object.fromEntries(new URLSearchParams(location.search));
  try {
    const done = (await module.render(view, m.slice(1), params)) || null;
    if (seq === routeSeq) cleanup = done;
    else if (done) done(); // the person navigated on while this page was loading
  } catch (error) {
    if (seq === routeSeq) view.append(h("p", { class: "form-error", role: "alert" }, error.message || String(error)));
  }
  const heading = main.querySelector("h1");
  if (heading && document.activeElement === document.body) heading.setAttribute("tabindex", "-1");
}

document.addEventListener("click", (event) => {
  const a = /** @type {HTMLAnchorElement | null} */ (/** @type {Element} */ (event.target).closest("a[href]"));
  if (!a || a.target || a.hasAttribute("download") || event.ctrlKey || event.metaKey || event.shiftKey) return;
  const url = new URL(a.href, location.href);
  const ownPage = ["/api/", "/static/", "/docs", "/scene/"].some((p) => url.pathname.startsWith(p)); // not the app's
  if (url.origin !== location.origin || ownPage) return;
  event.preventDefault();
  navigate(url.pathname + url.search);
});

window.addEventListener("popstate", route);

onUnauthorized(() => {
  session.clear();
  announce("Your session ended; sign in again.", "error", { keep: true });
  navigate(`/login?next=${encodeURIComponent(location.pathname + location.search)}`, { replace: true });
});

route();
