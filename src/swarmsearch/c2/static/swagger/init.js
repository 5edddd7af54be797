// Starts Swagger UI on /docs from the vendored bundle (no inline script: the page's CSP
// forbids them). Same-origin requests carry the CSRF header the server asks for.
window.ui = SwaggerUIBundle({
  url: "/openapi.json",
  dom_id: "#swagger-ui",
  deepLinking: true,
  presets: [SwaggerUIBundle.presets.apis],
  layout: "BaseLayout",
  requestInterceptor: (req) => {
    req.headers["X-Swarmsearch-CSRF"] = "1";
    return req;
  },
});
