"""The FastAPI application: the API, the panel at `/` and the API's docs at `/docs`, all served
from this process (no page asks any other host for anything), in front of the rig's process,
reached over its socket.

Start-up waits for the rig (so the port answers only once there is a rig behind it), opens
the catalog for reading, and builds the OpenAPI schema once: `/openapi.json` is then a copy.
"""

from __future__ import annotations

import asyncio
import math
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from pathlib import Path
from typing import Any

from fastapi import FastAPI, Request
from fastapi.encoders import jsonable_encoder
from fastapi.exceptions import RequestValidationError
from fastapi.middleware.cors import CORSMiddleware
from fastapi.openapi.docs import get_swagger_ui_html
from fastapi.responses import HTMLResponse, JSONResponse
from fastapi.staticfiles import StaticFiles
from pydantic import BaseModel

from app.api_process import routes, ws
from app.api_process.access import Access
from app.api_process.context import COMMANDS_IN_FLIGHT, Api
from app.api_process.guard import RequestGuard
from app.api_process.headers import SecurityHeaders
from app.api_process.hosts import HostGuard, allowed_names
from app.api_process.link import RigLink
from app.api_process.video import VideoHub
from app.api_process.web import web_root
from app.campaigns.spec import Campaign
from app.config import RigConfig
from app.records.catalog import Catalog

SWAGGER = "/vendor/swagger-ui"
RIG_TIMEOUT_S = 300.0  # the rig's first start on a machine compiles the twin


MAX_ECHO_CHARS = 200


def _json_safe(value: Any) -> Any:
    """`value` with every NaN and infinity as text (JSON has no spelling for them), and every
    string short and whole: a refusal echoes what it refused, never megabytes of it, and a
    lone surrogate (half a character) cannot be encoded into the reply."""
    if isinstance(value, float) and not math.isfinite(value):
        return str(value)
    if isinstance(value, str):
        short = value if len(value) <= MAX_ECHO_CHARS else value[: MAX_ECHO_CHARS - 1] + "…"
        return short.encode(errors="backslashreplace").decode()
    if isinstance(value, dict):
        return {k: _json_safe(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_json_safe(v) for v in value]
    return value


def create_app(
    config: RigConfig,
    data_root: Path,
    rig_socket: Path,
    *,
    priority: str = "as started",
    rig_timeout_s: float = RIG_TIMEOUT_S,
    bound_host: str = "127.0.0.1",
) -> FastAPI:
    api = Api(config, data_root, RigLink(rig_socket, config.server.display_fps), priority)

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        api.commands = asyncio.Semaphore(COMMANDS_IN_FLIGHT)  # this event loop's
        await api.link.start(rig_timeout_s)
        api.video = VideoHub(api.link, config.server.display_fps)
        live = api.link.status.get("read_only") is None
        api.catalog = Catalog(data_root / "catalog.sqlite", read_only=True, live=live)
        try:
            yield
        finally:
            api.video.close()
            api.catalog.close()
            await api.link.close()

    app = FastAPI(
        title="helixlab",
        summary="The magneto-acoustic microswimmer rig: state, control, runs and campaigns.",
        lifespan=lifespan,
        docs_url=None,  # FastAPI's own page loads Swagger UI from a CDN; ours is vendored
        redoc_url=None,
    )
    app.state.api = api
    app.state.access = Access(config.server.tokens)
    origins = config.server.cors_origins
    app.add_middleware(RequestGuard, access=app.state.access, origins=origins)
    app.add_middleware(HostGuard, names=allowed_names(config.server.hosts, bound_host))
    app.add_middleware(SecurityHeaders)
    if origins:
        app.add_middleware(
            CORSMiddleware,
            allow_origins=origins,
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
    _add_schema(app.openapi(), Campaign)  # built now, once: /openapi.json is then a copy
    return app


def _add_schema(openapi: dict[str, Any], model: type[BaseModel]) -> None:
    """`model`'s schema among the components, for a body that a route reads itself."""
    schema = model.model_json_schema(ref_template="#/components/schemas/{model}")
    components = openapi.setdefault("components", {}).setdefault("schemas", {})
    for name, definition in schema.pop("$defs", {}).items():
        components.setdefault(name, definition)
    components[model.__name__] = schema
