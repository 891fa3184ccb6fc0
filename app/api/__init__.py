"""The HTTP layer: the routes and the parts they use, each named for its job (docs/layout.md, "How the code is arranged")."""
