"""The HTTP API's routers, one module per resource (mounted under /api by server.app)."""
