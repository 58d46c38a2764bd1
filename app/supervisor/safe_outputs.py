"""Outputs made safe from outside the server, through connections of the supervisor's own,
opened only once the server is dead (it never holds a task on the server's channels).

Each output is tried whatever became of the others, and what was done is said in words for
the run's event log. Instruments simulated inside the server's process ended with it.
"""

from __future__ import annotations

import contextlib
import functools

import pyvisa

from app.config import RigConfig
from drivers.agilent33220a import Agilent33220A
from drivers.base import InstrumentError

GENERATOR_TIMEOUT_S = 0.5  # a generator that answers at all answers within milliseconds


def make_outputs_safe(config: RigConfig) -> list[str]:
    """Generator output off, then coils to 0 V; what was done (or why it could not be)."""
    done = []
    for name, action in (("generator", _generator_off), ("coils", _coils_to_zero)):
        try:
            done.append(action(config))
        except Exception as error:  # whatever failed here, the other output is still tried
            done.append(f"{name}: COULD NOT make safe: {error!r}")
    return done


def _generator_off(config: RigConfig) -> str:
    if config.generator.simulated:
        return "generator: simulated in the server's process, ended with it"
    g = config.generator
    driver = Agilent33220A(
        g.visa_resource, load_ohm=g.load_ohm, timeout_s=min(g.timeout_s, GENERATOR_TIMEOUT_S)
    )
    try:
        driver.open_silenced()  # *CLS and OUTP OFF, nothing else: the coils are next
        if driver.output_is_on():
            return f"generator at {g.visa_resource}: OUTPUT STILL ON after OUTP OFF"
        return f"generator at {g.visa_resource}: output off (read back)"
    except InstrumentError as error:
        return f"generator at {g.visa_resource}: COULD NOT switch off: {error}"
    finally:
        with contextlib.suppress(InstrumentError):
            driver.close()


def _coils_to_zero(config: RigConfig) -> str:
    c, d = config.coils, config.daq
    if c.simulated:
        return "coils: simulated in the server's process, ended with it"
    import nidaqmx
    import nidaqmx.errors

    from drivers.nidaq import grpc_session, reset_device, write_line, write_zero_volts

    where = f"{d.device} via {c.grpc_address}" if c.grpc_address else d.device
    channels = [f"{d.device}/{a.daq_channel}" for a in c.axes]
    enable = f"{d.device}/{c.enable_line}" if c.enable_line else ""
    options, close = grpc_session(c.grpc_address) if c.grpc_address else (None, _nothing)
    fresh_task = functools.partial(nidaqmx.Task, grpc_options=options)
    try:
        try:
            write_zero_volts(fresh_task, channels, d.range_v)
            done = f"coils: 0 V written on {', '.join(channels)}"
            if enable:  # low: the amplifiers disabled whatever their set-points
                write_line(fresh_task, enable, False)
                done += f", Enable {enable} low"
            return f"{done} ({where})"
        except nidaqmx.errors.Error as error:
            first = f"{error}".splitlines()[0]
        try:
            reset_device(d.device, options)
            lines = " and its lines low" if enable else ""
            return f"coils: {where} reset to 0 V{lines} (a fresh task could not write: {first})"
        except nidaqmx.errors.Error as error:
            return f"coils: COULD NOT zero {where}: {first}; reset: {error}"
    finally:
        close()


def _nothing() -> None:
    pass


def preload(config: RigConfig) -> None:
    """Import now what making safe will use, so that it does not wait for imports then: they
    took 0.23 s of a first making safe's 0.31 s here (0.07 s once imported), and more on a
    busy machine. Nothing is opened: a resource manager is no connection."""
    if not config.generator.simulated:
        pyvisa.ResourceManager("@py").close()  # imports pyvisa-py's backend and its sessions
    if not config.coils.simulated:
        import drivers.nidaq  # noqa: F401

        if config.coils.grpc_address:
            import grpc  # noqa: F401
            import nidaqmx._grpc_interpreter  # noqa: F401  (nidaqmx's, at a first gRPC task)
