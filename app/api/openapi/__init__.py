"""The OpenAPI document's finishing touches: Swagger UI and ReDoc served from the package, and an example value
for every field."""
