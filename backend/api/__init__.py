"""The FastAPI application: ``create_app`` builds it; routers live in ``backend.api.routers``."""
