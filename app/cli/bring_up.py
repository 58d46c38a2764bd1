"""The bring-up report `helixlab check-rig` prints: per instrument what was opened and what it
made of the configuration, each finding judged pass, warn or fail with the reason.

The instruments report facts (the coil output's `bring_up`, the generator's identity and error
queue, what the camera accepted); the judgement is here, against the configuration: the frame
period, the Enable line, the frame rate asked for. One instrument's failure is a finding, never
a traceback, and the others are still looked at.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterator
from dataclasses import asdict, dataclass
from typing import Any, Literal

import numpy as np

from app.config import RigConfig
from app.hardware_chain import hardware_chain, refusal
from app.rig import assemble, make_camera, make_coil_output, open_generator
from drivers.base import (
    Camera,
    CameraSettings,
    CoilBringUp,
    CoilOutput,
    FunctionGenerator,
    InstrumentError,
)

Verdict = Literal["pass", "warn", "fail"]
MAX_FRAMES_TO_COIL = 2.0  # frame → coil within two frame periods: one to see, one to act
GRAB_TIMEOUT_S = 2.0


@dataclass(frozen=True)
class Finding:
    instrument: str  # "rig", "coils", "generator", "camera"
    item: str
    value: Any
    verdict: Verdict
    reason: str

    def as_json(self) -> dict[str, Any]:
        return asdict(self)


def bring_up(config: RigConfig) -> list[Finding]:
    """Assemble the rig, look at each instrument, close it (outputs off). When the rig does
    not come up, each real instrument is opened by itself, so that every one's problem is
    said, not only the first one's."""
    chain = list(_hardware_chain(config))
    try:
        rig = assemble(config)
    except (InstrumentError, ValueError) as error:
        failed_rig = Finding("rig", "assembly", None, "fail", f"the rig did not come up: {error}")
        return [*chain, failed_rig, *_alone(config)]
    with rig:
        return [
            *chain,
            *_look("coils", lambda: _coils(rig.coils, config)),
            *_look("generator", lambda: _generator(rig.generator, config)),
            *_look("camera", lambda: _camera(rig.camera, rig.camera_settings, config)),
        ]


def _hardware_chain(config: RigConfig) -> Iterator[Finding]:
    """What bounds the outputs when no software can act (`app.hardware_chain`)."""
    chain = hardware_chain(config)
    why_not = refusal(chain)
    for missing in chain.missing:
        yield Finding("safety", "hardware chain", f"no {missing}", "fail", why_not or missing)
    for waiver in chain.waivers:
        yield Finding("safety", "waived", waiver, "warn", "waived in the configuration")
    bounds = {"coils": chain.coils_bound_ms, "transducer": chain.transducer_bound_ms}
    held = ", ".join(chain.held_lines) or "no line"
    said = (
        f"the card's watchdog holds {held}: after a freeze of the PC, the amplifiers disabled "
        f"within {_ms(chain.coils_bound_ms)}, the transducer undriven within "
        f"{_ms(chain.transducer_bound_ms)}; a frozen engine alone: its field ramped off and "
        f"the lines dropped by the coil streamer after {config.coils.engine_deadman_ms:g} ms"
    )
    simulated = config.coils.simulated and config.generator.simulated
    yield Finding(
        "safety", "bound after a freeze (ms)", bounds, "pass" if simulated or not chain.missing
        else "fail", said if chain.held_lines else "simulated: the outputs end with the server",
    )  # fmt: skip


def _ms(bound_ms: float | None) -> str:
    return "— (not wired)" if bound_ms is None else f"{bound_ms:g} ms"


def failed(findings: list[Finding]) -> bool:
    return any(f.verdict == "fail" for f in findings)


def _look(instrument: str, findings: Callable[[], Iterator[Finding]]) -> list[Finding]:
    """Its findings; what went wrong on the way as a failed one (never a traceback)."""
    try:
        return list(findings())
    except (InstrumentError, ValueError) as error:
        return [Finding(instrument, "read", None, "fail", str(error))]


def _alone(config: RigConfig) -> list[Finding]:
    """The real instruments, each opened by itself (the simulated ones need the whole rig)."""
    found = []
    if not config.coils.simulated:
        found += _look("coils", lambda: _coils_alone(config))
    if not config.generator.simulated:
        found += _look("generator", lambda: _generator_alone(config))
    if config.camera.backend != "simulated":
        found += _look("camera", lambda: _camera_alone(config))
    return found


def _coils_alone(config: RigConfig) -> Iterator[Finding]:
    output = make_coil_output(config, None, config.coils.grpc_address, None)
    output.start()
    try:
        yield from list(_coils(output, config))
    finally:
        output.stop()


def _generator_alone(config: RigConfig) -> Iterator[Finding]:
    with contextlib.ExitStack() as opened:
        yield from list(_generator(open_generator(config, None, opened), config))


def _camera_alone(config: RigConfig) -> Iterator[Finding]:
    camera = make_camera(config, None, None, None, None)
    settings = camera.open()
    try:
        yield from list(_camera(camera, settings, config))
    finally:
        camera.close()


def _judged(
    instrument: str, item: str, value: Any, ok: bool, fine: str, wrong: str, bad: Verdict = "warn"
) -> Finding:
    """PASS with `fine` when `ok`, else `bad` with `wrong`."""
    return Finding(instrument, item, value, "pass" if ok else bad, fine if ok else wrong)


def _coils(coils: CoilOutput, config: RigConfig) -> Iterator[Finding]:
    up = coils.bring_up()
    fps = config.camera.fps
    yield Finding("coils", "opened", {"path": up.path, "device": up.device}, "pass", "streaming")
    yield _judged(
        "coils", "sample rate (Hz)", up.rate_hz,
        abs(up.rate_hz - up.rate_hz_asked) <= 1e-9 * up.rate_hz_asked, "as asked",
        f"the clock's divider made {up.rate_hz:.6f} Hz of the {up.rate_hz_asked:g} Hz asked; "
        "samples are computed at the rate set",
    )  # fmt: skip
    fifo = "none" if up.onboard_fifo_samples is None else f"{up.onboard_fifo_samples} samples"
    buffers = {"host": up.host_buffer_samples, "onboard_fifo": up.onboard_fifo_samples,
               "lead": up.lead_samples, "chunk": up.chunk_samples}  # fmt: skip
    yield Finding(
        "coils", "buffers (samples per channel)", buffers, "pass",
        f"host buffer {up.host_buffer_samples}, onboard FIFO {fifo}; the writer keeps at most "
        f"{up.lead_samples} unplayed, wherever they wait",
    )  # fmt: skip
    frames = 1.0 + up.update_latency_s * fps  # a frame to see and act, then to the outputs
    said = (
        f"frame → coil at most {frames:.2f} frames at {fps:g} fps (a frame to see and act, then "
        f"{up.update_latency_s * 1e3:.1f} ms to the outputs)"
    )
    yield _judged(
        "coils", "latency (ms)", up.update_latency_s * 1e3, frames < MAX_FRAMES_TO_COIL, said,
        f"{said}; over {MAX_FRAMES_TO_COIL:g}: shorten [daq] chunk_ms and lead_ms",
    )  # fmt: skip
    yield _watchdog(up.enable_line, up.watchdog_armed, config.coils.simulated)
    yield from _outputs_left(up)
    yield _judged(
        "coils", "Ready line", up.ready_line or None, bool(up.ready_line) or config.coils.simulated,
        "read at every check" if up.ready_line else "not wired (simulated)",
        "not wired: an amplifier's over-current or over-temperature trip stays invisible",
    )  # fmt: skip
    coils.check()
    yield Finding("coils", "stream", "running", "pass", "no fault, watchdog not expired, ready")


def _watchdog(line: str, armed: bool, simulated: bool) -> Finding:
    if not line:
        return _judged(
            "coils", "Enable line", None, simulated, "not wired (simulated)",
            "not wired: if helixlab dies the amplifiers stay enabled (the supervisor zeroes "
            "their set-points)",
        )  # fmt: skip
    return _judged(
        "coils", "Enable line", line, armed,
        "high while the chain proves alive; the card's watchdog timer drops it otherwise",
        "the card has no watchdog timer: only software drops the line",
        bad="warn" if simulated else "fail",
    )  # fmt: skip


def _outputs_left(up: CoilBringUp) -> Iterator[Finding]:
    """What the card leaves on the set-points by itself, as the driver tried it at start (not
    every model can: the amplifiers' Enable is what the safety rests on)."""
    held = "the set-points hold their last value; Enable low is what disables the amplifiers"
    for item, tried, when in (
        ("AO idle output", up.idle_output, "once the stream stops"),
        ("AO watchdog expiration states", up.watchdog_expiry_output, "on the watchdog's expiry"),
    ):
        if tried:
            yield _judged(
                "coils", item, tried, tried == "0 V", f"0 V {when}", f"{tried}: {held} {when}"
            )


def _generator(generator: FunctionGenerator, config: RigConfig) -> Iterator[Finding]:
    yield Finding("generator", "identity", generator.identity, "pass", "a 33220A")
    settings = generator.read_settings()  # raises if its known state does not hold
    yield Finding(
        "generator", "known state", "sine, Vpp, burst triggered, no modulation or sweep", "pass",
        f"load {config.generator.load_ohm:g} Ω; read back with every value",
    )  # fmt: skip
    yield _judged(
        "generator", "output", "on" if settings.output_on else "off", not settings.output_on,
        "off until ACOUSTIC", "on outside ACOUSTIC", bad="fail",
    )  # fmt: skip
    errors = generator.error_queue()
    yield _judged(
        "generator", "error queue", errors, not errors, "empty",
        "the instrument reported errors (read and cleared)",
    )  # fmt: skip


def _camera(camera: Camera, accepted: CameraSettings, config: RigConfig) -> Iterator[Finding]:
    c = config.camera
    size = {"backend": c.backend, "width_px": accepted.width_px, "height_px": accepted.height_px}
    yield Finding("camera", "opened", size, "pass", "as configured")
    yield _judged(
        "camera", "frame rate (fps)", accepted.fps, accepted.fps >= 0.99 * c.fps,
        "the rate it runs at, as configured",
        f"the camera runs at {accepted.fps:g} fps, not the {c.fps:g} fps configured: the loop, "
        "its gains and the recording assume the configured rate",
        bad="fail",
    )  # fmt: skip
    if accepted.exposure_us is not None:
        half_frame_us = 0.5e6 / c.fps
        yield _judged(
            "camera", "exposure (µs), gain (dB)", [accepted.exposure_us, accepted.gain_db],
            accepted.exposure_us <= half_frame_us, "set by hand, auto off",
            f"set by hand, auto off; over half the frame period ({half_frame_us:.0f} µs): the "
            "swimmer blurs as it moves",
        )  # fmt: skip
    frame = camera.grab(timeout_s=GRAB_TIMEOUT_S)
    grey = float(np.mean(frame.image))
    shot = {"number": frame.number, "shape_px": list(frame.image.shape), "mean_grey": grey}
    yield _judged(
        "camera", "frame", shot, 5.0 < grey < 250.0, "grabbed",
        "grabbed, but nearly all black or white: exposure and light",
    )  # fmt: skip
