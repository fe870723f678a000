// Swagger UI for SonoSpine's OpenAPI document, from the assets the backend serves itself (no CDN, no inline
// script: the page works offline and under a strict Content-Security-Policy).
window.addEventListener("load", () => {
  window.ui = SwaggerUIBundle({
    url: "/openapi.json",
    dom_id: "#swagger-ui",
    deepLinking: true,
    presets: [SwaggerUIBundle.presets.apis, SwaggerUIStandalonePreset],
    layout: "StandaloneLayout",
    persistAuthorization: false,
  });
});
