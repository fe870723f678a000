// The API documentation (Swagger UI from the package, no CDN). The OpenAPI document is for signed-in users only,
// so the page fetches it with the console's session token; without a session it goes to the sign-in page first.

import { accessToken } from "./api.js";

async function start() {
  if (!(await accessToken())) {
    location.replace(`/login?next=${encodeURIComponent("/docs")}`);
    return;
  }
  // @ts-ignore -- the vendored bundle defines SwaggerUIBundle on window
  window.SwaggerUIBundle({
    url: "/openapi.json",
    dom_id: "#swagger-ui",
    // Every request the page makes (the document, "Try it out") carries the signed-in user's current token.
    requestInterceptor: async (request) => {
      request.headers.Authorization = `Bearer ${await accessToken()}`;
      return request;
    },
  });
}

if (document.readyState === "complete") start();
else window.addEventListener("load", start);
