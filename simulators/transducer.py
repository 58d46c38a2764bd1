"""From the function generator's output connector to the pressure in the channel.

Generator → RF power amplifier (fixed gain in dB, 50 Ω input, saturating at a maximum output)
→ immersed transducer (pressure per volt, from the hydrophone calibration: 162.5 and 650 kPa
at 50 and 200 V, 3.25 kPa/V, at its centre frequency) → the twin's `AcousticField`. Off its
centre the transducer's pressure per volt falls, to half (−6 dB) at its band's edges: a
Gaussian in frequency on each side (the shape of a broadband immersion transducer's response,
scaled to its datasheet band; no band given, the response is flat). Only a sine drives the
transducer as modelled; triggered bursts count when triggered internally (`TRIG:SOUR IMM`), at
the generator's burst period. Bursts that wait for external or bus triggers, gated bursts and other
waveforms are not modelled and leave the channel silent.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from simulators.agilent33220a import GeneratorOutput
from simulators.twin.acoustics import AcousticField, Burst, Wave


@dataclass(frozen=True)
class AcousticChain:
    rf_gain_db: float = 55.0
    rf_input_ohm: float = 50.0
    rf_max_output_vpp: float = 400.0
    pressure_pa_per_v: float = 3.25e3
    wave: Wave = "standing"
    centre_hz: float | None = None
    band_hz: tuple[float, float] | None = None  # where the response is half the centre's

    def response(self, frequency_hz: float) -> float:
        """Pressure per volt at `frequency_hz` over that at the centre."""
        if self.centre_hz is None or self.band_hz is None:
            return 1.0
        low, high = self.band_hz
        half_width_hz = (
            self.centre_hz - low if frequency_hz < self.centre_hz else high - self.centre_hz
        )
        return math.exp(-math.log(2.0) * ((frequency_hz - self.centre_hz) / half_width_hz) ** 2)

    def transducer_vpp(self, output: GeneratorOutput) -> float:
        return self._amplified(output.vpp_into(self.rf_input_ohm))

    def _amplified(self, input_vpp: float) -> float:
        gain = math.pow(10.0, self.rf_gain_db / 20.0)
        return min(input_vpp * gain, self.rf_max_output_vpp)

    def field_at(self, input_vpp: float, frequency_hz: float, burst: Burst | None) -> AcousticField:
        """The field a sine of `input_vpp` at the RF amplifier's input makes (a burst's duty
        counted as the time-averaged force counts it)."""
        return AcousticField(
            frequency_hz=frequency_hz,
            pressure_amplitude_pa=self.pressure_pa_per_v
            * self.response(frequency_hz)
            * self._amplified(input_vpp),
            wave=self.wave,
            burst=burst,
        )

    def field(self, output: GeneratorOutput) -> AcousticField | None:
        """The acoustic field this generator output makes, or None for silence."""
        if not output.output_on or output.function != "SIN":
            return None
        burst = None
        if output.burst_on:
            internal = output.burst_mode == "TRIG" and output.trigger_source == "IMM"
            if not internal or math.isinf(output.burst_cycles):
                return None
            burst = Burst(int(output.burst_cycles), 1.0 / output.burst_period_s)
        return self.field_at(output.vpp_into(self.rf_input_ohm), output.frequency_hz, burst)
