"""The rig's process, assembled: the service (engine, instruments, recorder, campaigns, lock,
heartbeat), the frame ring, the publisher and the listener on the rig's socket. `python -m
app.rig_process` runs one until it is told to stop; `helixlab serve --no-supervisor` and the
in-process API tests run one in threads beside the API."""

from __future__ import annotations

import contextlib
import dataclasses
import logging
import os
from pathlib import Path
from typing import Any

from app.config import RigConfig
from app.protocol import PROTOCOL_VERSION, SOCKET_POINTER, FrameRing, rig_socket
from app.rig_process.publisher import Publisher, telemetry_message
from app.rig_process.requests import Requests
from app.rig_process.service import RigService
from app.rig_process.sessions import Listener, Session
from app.supervisor.heartbeat import HeartbeatSender

log = logging.getLogger(__name__)


class RigHost:
    def __init__(
        self,
        config: RigConfig,
        data_root: Path,
        *,
        virtual_time: bool = False,
        heartbeat: HeartbeatSender | None = None,
        priority: str = "as started",
    ) -> None:
        self.service = RigService(config, data_root, virtual_time=virtual_time, heartbeat=heartbeat)
        try:
            camera = config.camera
            self.ring = FrameRing.create(camera.height_px, camera.width_px)
            self.publisher = Publisher(self.service, self.ring)
            self.requests = Requests(self.service, self.publisher)
            self.description = describe(self.service, priority)
            self.listener = Listener(
                rig_socket(data_root),
                self._welcome,
                self.ring.fileno(),
                self.requests,
                self.publisher.unsubscribe,
            )
            point_to(data_root, self.listener.path)
        except BaseException:
            self.service.close()
            raise

    @property
    def socket_path(self) -> Path:
        return self.listener.path

    @property
    def sessions(self) -> list[Session]:
        return self.listener.sessions

    def _welcome(self, client: str) -> dict[str, Any]:
        engine = self.service.engine
        last = engine.last
        telemetry = None if last is None else telemetry_message(last, self.service.live.latest)
        return {
            "type": "welcome",
            "protocol": PROTOCOL_VERSION,
            "rig": self.description,
            "status": self.publisher.status(),
            "engine": {
                "mode": engine.mode.value,
                "fault": engine.fault,
                "frame": engine.frame,
                "time_s": engine.time_s,
                "telemetry": telemetry,
            },
            "ring": {"slots": self.ring.slots, "height": self.ring.height, "width": self.ring.width}
            if client == "api"
            else None,
        }

    def make_safe(self, reason: str) -> None:
        self.service.make_safe(reason)

    def close(self) -> None:
        """No new clients; the rig stopped with its outputs off; the frames freed."""
        self.listener.close()
        self.service.close()
        self.publisher.close()
        self.ring.close()

    def __enter__(self) -> RigHost:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def describe(service: RigService, priority: str) -> dict[str, Any]:
    """What the API tells of the rig and does not change while it runs."""
    config, rig = service.config, service.rig
    coils = rig.coils.limits
    generator = rig.generator.limits
    vision = service.engine.vision
    limit = service.heartbeat_limit
    return {
        "instruments": {
            "coils": {
                "simulated": config.coils.simulated,
                "update_latency_s": rig.coils.update_latency_s,
            },
            "generator": {
                "simulated": config.generator.simulated,
                "transducer": config.transducer.profile,
            },
            "camera": {"backend": config.camera.backend, "fps": config.camera.fps},
        },
        "limits": {
            "field_max_mt": coils.field_max_t * 1e3,
            "coil_current_limit_a": coils.current_limit_a,
            "daq_range_v": coils.daq_range_v,
            "rf_max_input_vpp": generator.rf_max_input_vpp,
            "transducer_max_vpp": generator.transducer_max_vpp,
            "transducer_power_max_mw": generator.power_max_w * 1e3,
            "transducer_band_hz": generator.transducer_band_hz,
        },
        "generator_limits": dataclasses.asdict(generator),  # for previews in the API
        "view": {
            "xy": dataclasses.asdict(vision.xy),
            "xz": dataclasses.asdict(vision.xz),
            "mm_per_px": vision.mm_per_px,
            "x_origin_mm": vision.x_origin_mm,
            "y_sign": vision.y_sign,
            "z_sign": vision.z_sign,
        },
        "camera_fps": config.camera.fps,
        "supervision": {
            "supervised": service.heartbeat is not None,
            "heartbeat_limit_ms": limit.limit_s * 1e3,
            "heartbeat_limit_reason": limit.reason,
            "engine_timeout_ms": config.supervisor.engine_timeout_s * 1e3,
        },
        "process": {"pid": os.getpid(), "priority": priority},
        "virtual_time": service.virtual_time,
    }


def point_to(data_root: Path, socket_path: Path) -> None:
    """The socket's path into the data root (`SOCKET_POINTER`), replaced whole: a shell that
    knows the data root finds the rig whatever its runtime directory."""
    pointer = data_root / SOCKET_POINTER
    written = pointer.with_name(pointer.name + ".new")
    try:
        written.write_text(str(socket_path))
        written.chmod(0o600)
        written.replace(pointer)
    except OSError as error:  # a full or read-only data disk: the rig serves all the same
        log.warning(
            "cannot write %s (%s): `helixlab estop` finds the rig only from a shell with its "
            "runtime directory",
            pointer, error.strerror,
        )  # fmt: skip
        with contextlib.suppress(OSError):
            written.unlink()
