"""What the API's routes work with, one per application."""

from __future__ import annotations

import asyncio
from dataclasses import dataclass, field
from pathlib import Path

from app.api_process.intake import Intake
from app.api_process.link import RigLink
from app.api_process.reports import Reports
from app.api_process.video import VideoHub
from app.config import RigConfig
from app.records.catalog import Catalog

COMMANDS_IN_FLIGHT = 4  # requests waiting for the engine at once; more wait here


@dataclass
class Api:
    """What the routes work with: the configuration's server part, the data root, and — once
    the rig answered — the link to it, the video, the reports, the campaigns' intake and
    the catalog."""

    config: RigConfig
    data_root: Path
    link: RigLink
    priority: str = "as started"  # this process's scheduling, in words
    reports: Reports = field(default_factory=Reports)
    intake: Intake = field(default_factory=Intake)
    video: VideoHub | None = None
    catalog: Catalog | None = None
    commands: asyncio.Semaphore = field(
        default_factory=lambda: asyncio.Semaphore(COMMANDS_IN_FLIGHT)
    )
