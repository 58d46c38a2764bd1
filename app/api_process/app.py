"""The FastAPI application around a running `Service`: the API, the panel at `/` and the API's
docs at `/docs`, all served from this process (no page asks any other host for anything)."""

from __future__ import annotations

import asyncio
import math
import sqlite3
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from typing import Any

from fastapi import FastAPI, Request
from fastapi.encoders import jsonable_encoder
from fastapi.exceptions import RequestValidationError
from fastapi.middleware.cors import CORSMiddleware
from fastapi.openapi.docs import get_swagger_ui_html
from fastapi.responses import HTMLResponse, JSONResponse
from fastapi.staticfiles import StaticFiles

from app.api_process import routes, ws
from app.api_process.access import Access
from app.api_process.guard import RequestGuard
from app.api_process.web import web_root
from app.rig_process.service import Service

SWAGGER = "/vendor/swagger-ui"


def _json_safe(value: Any) -> Any:
    """`value` with every NaN and infinity as text: JSON has no spelling for them."""
    if isinstance(value, float) and not math.isfinite(value):
        return str(value)
    if isinstance(value, dict):
        return {k: _json_safe(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_json_safe(v) for v in value]
    return value


def create_app(service: Service, *, close_on_shutdown: bool = True) -> FastAPI:
    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        service.hub.bind(asyncio.get_running_loop())
        try:
            yield
        finally:
            if close_on_shutdown:
                await asyncio.to_thread(service.close)

    app = FastAPI(
        title="helixlab",
        summary="The magneto-acoustic microswimmer rig: state, control, runs and campaigns.",
        lifespan=lifespan,
        docs_url=None,  # FastAPI's own page loads Swagger UI from a CDN; ours is vendored
        redoc_url=None,
    )
    app.state.service = service
    app.state.access = Access(service.config.server.tokens)
    origins = service.config.server.cors_origins
    app.add_middleware(RequestGuard, access=app.state.access, origins=origins)
    if service.config.server.cors_origins:
        app.add_middleware(
            CORSMiddleware,
            allow_origins=service.config.server.cors_origins,
            allow_credentials=True,
            allow_methods=["*"],
            allow_headers=["*"],
        )
    app.include_router(routes.router)
    app.include_router(ws.router)

    @app.exception_handler(RequestValidationError)
    async def refused(request: Request, error: RequestValidationError) -> JSONResponse:
        """422 naming each field, its value and the rule, even for a NaN (said as text)."""
        return JSONResponse({"detail": _json_safe(jsonable_encoder(error.errors()))}, 422)

    @app.exception_handler(sqlite3.OperationalError)  # full, read-only: not a bug's error
    async def catalog_failed(request: Request, error: sqlite3.OperationalError) -> JSONResponse:
        """The catalog cannot be written (a full disk, read-only): said, not a bare 500."""
        return JSONResponse({"detail": f"the run catalog cannot be written: {error}"}, 507)

    @app.get("/docs", include_in_schema=False)
    async def docs() -> HTMLResponse:
        return get_swagger_ui_html(
            openapi_url=app.openapi_url or "/openapi.json",
            title="helixlab API",
            swagger_js_url=f"{SWAGGER}/swagger-ui-bundle.js",
            swagger_css_url=f"{SWAGGER}/swagger-ui.css",
            swagger_favicon_url="data:,",
            swagger_ui_parameters={"validatorUrl": None},
        )

    app.mount("/", StaticFiles(directory=web_root(), html=True), name="panel")
    return app
