"""Agilent (Keysight) 33220A function generator over VISA (pyvisa, pyvisa-py backend).

Any VISA resource works: `USB0::0x0957::0x0407::<serial>::INSTR`, `GPIB0::10::INSTR`,
`TCPIP0::<host>::inst0::INSTR`, `TCPIP0::<host>::5025::SOCKET`. Every setting is followed by
draining `SYSTem:ERRor?`; any error the instrument reports is raised with its own words, after
switching the output off. `apply` configures with the output off, reads every value back, and
only then switches the output on as asked.

The load is set explicitly (`OUTP:LOAD 50`, the RF amplifier's input), so amplitudes are Vpp
across the amplifier. After an I/O failure the next call reconnects.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable
from dataclasses import replace
from typing import TypeVar

import pyvisa
from pyvisa import constants
from pyvisa.errors import VisaIOError

from drivers.base import (
    BurstSettings,
    GeneratorSettings,
    InstrumentDisconnectedError,
    InstrumentError,
    InstrumentTimeoutError,
)

MAKERS = ("Agilent Technologies", "Keysight Technologies")
MODEL = "33220A"
BURST_GAP_S = 200e-9  # the instrument needs the period to exceed the burst by this much
READ_BACK_TOLERANCE = 1e-6  # relative
T = TypeVar("T")


def scpi_number(value: float) -> str:
    """Shortest exact decimal (1e-05, 3500000.0): no precision lost, unlike '%f'."""
    return repr(float(value))


class Agilent33220A:
    def __init__(
        self,
        resource: str,
        *,
        load_ohm: float = 50.0,
        timeout_s: float = 2.0,
        resource_manager: pyvisa.ResourceManager | None = None,
    ) -> None:
        self.resource = resource
        self.load_ohm = load_ohm
        self.timeout_s = timeout_s
        self._rm = resource_manager
        self._session: pyvisa.resources.MessageBasedResource | None = None
        self.identity = ""

    # --- session ------------------------------------------------------------------------

    def open(self) -> str:
        """Connect, check it is a 33220A, and put it in a known, safe state (output off)."""
        if self._rm is None:
            self._rm = pyvisa.ResourceManager("@py")
        try:
            session = self._rm.open_resource(
                self.resource,
                read_termination="\n",
                write_termination="\n",
                timeout=round(self.timeout_s * 1000),
            )
        except VisaIOError as error:
            raise InstrumentDisconnectedError(
                f"cannot reach the 33220A at {self.resource}: {error.description}"
            ) from error
        self._session = session  # type: ignore[assignment]
        identity = self._query("*IDN?")
        maker, _, rest = identity.partition(",")
        if maker not in MAKERS or rest.split(",")[0] != MODEL:
            self._drop()
            raise InstrumentError(
                f"expected an Agilent or Keysight {MODEL} at {self.resource}, found {identity!r}"
            )
        self.identity = identity
        self._send("*CLS")
        self._set("OUTP OFF")
        self._set(f"OUTP:LOAD {scpi_number(self.load_ohm)}")
        self._set("FUNC SIN")
        self._set("VOLT:UNIT VPP")
        self._set("BURS:MODE TRIG")
        return identity

    def close(self) -> None:
        if self._session is not None:
            try:
                self.output_off()
            finally:
                self._drop()

    def _drop(self) -> None:
        if self._session is not None:
            with contextlib.suppress(VisaIOError):  # closing a dead session: nothing to do
                self._session.close()
            self._session = None

    def _io(self) -> pyvisa.resources.MessageBasedResource:
        if self._session is None:
            self.open()
        assert self._session is not None
        return self._session

    def _guarded(self, action: str, call: Callable[[], T]) -> T:
        try:
            return call()
        except VisaIOError as error:
            self._drop()
            if error.error_code == constants.StatusCode.error_timeout:
                raise InstrumentTimeoutError(
                    f"33220A at {self.resource} did not answer {action!r} within {self.timeout_s} s"
                ) from error
            raise InstrumentDisconnectedError(
                f"lost the 33220A at {self.resource} during {action!r}: {error.description}"
            ) from error
        except OSError as error:  # pyvisa-py lets socket errors through (refused, reset)
            self._drop()
            raise InstrumentDisconnectedError(
                f"cannot reach the 33220A at {self.resource} ({action!r}): {error}"
            ) from error

    def _send(self, command: str) -> None:
        session = self._io()
        self._guarded(command, lambda: session.write(command))

    def _query(self, command: str) -> str:
        session = self._io()
        return self._guarded(command, lambda: session.query(command).strip())

    def _set(self, command: str) -> None:
        """Send one setting and raise whatever the instrument says about it.

        The setting and the first error query travel as one message: one round trip, and no
        write-then-query stall behind TCP's delayed acknowledgement (~40 ms). The queue is
        then drained."""
        answer = self._query(f"{command};:SYST:ERR?")
        errors = []
        for _ in range(32):  # the queue holds 20; more means it keeps erring
            code, _, message = answer.partition(",")
            if int(code) == 0:
                break
            errors.append(f"{int(code)},{message.strip()}")
            answer = self._query("SYST:ERR?")
        if errors:
            if not command.startswith("OUTP OFF"):
                self._send("OUTP OFF")
            raise InstrumentError(f"33220A refused {command!r}: {'; '.join(errors)}")

    # --- settings -----------------------------------------------------------------------

    def output_off(self) -> None:
        self._set("OUTP OFF")

    def apply(self, settings: GeneratorSettings) -> GeneratorSettings:
        _check_burst_fits(settings)
        current = self.read_settings()
        if _same_but_output(current, settings):
            self._set(f"OUTP {'ON' if settings.output_on else 'OFF'}")
            return self._verified(settings)
        self._set("OUTP OFF")
        self._set("BURS:STAT OFF")
        self._set(f"FREQ {scpi_number(settings.frequency_hz)}")
        # Offset to zero first: the amplitude's limit depends on the offset in force.
        self._set("VOLT:OFFS 0")
        self._set(f"VOLT {scpi_number(settings.amplitude_vpp)}")
        self._set(f"VOLT:OFFS {scpi_number(settings.offset_v)}")
        burst = settings.burst
        if burst is not None:
            self._set(f"TRIG:SOUR {burst.trigger_source}")
            self._set("BURS:NCYC 1")  # so that any new period is acceptable
            self._set(f"BURS:INT:PER {scpi_number(burst.period_s)}")
            self._set(f"BURS:NCYC {burst.cycles}")
            self._set(f"BURS:PHAS {scpi_number(burst.phase_deg)}")
            self._set("BURS:STAT ON")
        if settings.output_on:
            self._set("OUTP ON")
        return self._verified(settings)

    def read_settings(self) -> GeneratorSettings:
        """Everything that decides the output, in one compound query (one round trip: nine
        took the loop 50 ms in a busy process; IEEE 488.2 joins the answers with ';')."""
        queries = ("BURS:STAT?", "BURS:NCYC?", "BURS:INT:PER?", "BURS:PHAS?", "TRIG:SOUR?",
                   "FREQ?", "VOLT?", "VOLT:OFFS?", "OUTP?")  # fmt: skip
        message = ";:".join(queries)
        answers = self._query(message).split(";")
        if len(answers) != len(queries):
            raise InstrumentError(f"33220A answered {message!r} with {';'.join(answers)!r}")
        said = dict(zip(queries, (a.strip() for a in answers), strict=True))

        def number(query: str) -> float:
            try:
                return float(said[query])
            except ValueError:
                raise InstrumentError(f"33220A answered {query!r} with {said[query]!r}") from None

        burst = None
        if said["BURS:STAT?"] == "1":
            burst = BurstSettings(
                cycles=round(number("BURS:NCYC?")),
                rate_hz=1.0 / number("BURS:INT:PER?"),
                phase_deg=number("BURS:PHAS?"),
                trigger_source=said["TRIG:SOUR?"],  # type: ignore[arg-type]
            )
        return GeneratorSettings(
            frequency_hz=number("FREQ?"),
            amplitude_vpp=number("VOLT?"),
            offset_v=number("VOLT:OFFS?"),
            burst=burst,
            output_on=said["OUTP?"] == "1",
        )

    def _verified(self, wanted: GeneratorSettings) -> GeneratorSettings:
        got = self.read_settings()
        if not got.matches(wanted, READ_BACK_TOLERANCE):
            self._set("OUTP OFF")
            raise InstrumentError(f"33220A read back {got}, not the {wanted} asked for")
        return got


def _check_burst_fits(settings: GeneratorSettings) -> None:
    burst = settings.burst
    if burst is not None and burst.period_s < burst.cycles / settings.frequency_hz + BURST_GAP_S:
        raise ValueError(
            f"{burst.cycles} cycles at {settings.frequency_hz} Hz do not fit a burst period of "
            f"{burst.period_s} s (rate {burst.rate_hz} Hz)"
        )


def _same_but_output(a: GeneratorSettings, b: GeneratorSettings) -> bool:
    return a.matches(replace(b, output_on=a.output_on), READ_BACK_TOLERANCE)
