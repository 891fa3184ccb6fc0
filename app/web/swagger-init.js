// Starts Swagger UI on /docs (a file, not an inline script, so the page runs under script-src 'self').
// The page's <script data-openapi-url=…> says where the OpenAPI document is.
"use strict";
(function () {
  const url = document.currentScript.dataset.openapiUrl;
  window.addEventListener("DOMContentLoaded", function () {
    window.ui = SwaggerUIBundle({
      url: url,
      dom_id: "#swagger-ui",
      layout: "BaseLayout",
      presets: [SwaggerUIBundle.presets.apis, SwaggerUIBundle.SwaggerUIStandalonePreset],
      deepLinking: true,
      displayOperationId: true,
      showExtensions: true,
      showCommonExtensions: true,
      validatorUrl: null, // the default asks a public validator service for a badge
    });
  });
})();
