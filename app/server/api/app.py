"""The FastAPI application around a running `Service`."""

from __future__ import annotations

import asyncio
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager

from fastapi import FastAPI
from fastapi.middleware.cors import CORSMiddleware

from app.server.api import routes, ws
from app.server.api.access import Access
from app.server.service import Service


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
    )
    app.state.service = service
    app.state.access = Access(service.config.server.tokens)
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
    return app
