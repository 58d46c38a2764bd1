"""The simulated device's analog outputs into the current amplifiers and the twin.

The twin takes each coil current as a sinusoid, so every block of samples the device plays
(`block_s` of them, 10 ms by default) becomes, per channel, the sinusoid that fits it exactly —
a sampled sine's three-term recurrence gives its frequency, a linear fit its amplitude, phase and
offset — and the amplifier model turns that into the current the twin feels from the block's
first sample on. A block that is not a sine (a ramp) gets its best fit; a value set on demand,
or held when a generation stops, is a constant current from then on.

`before_frame(t)` is the simulated camera's hook: it advances the device's (stepped) time to the
end of the coming frame, which plays what the writer has supplied, and it fires any fault that
the configuration scheduled for that time.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from drivers.base import AxisSine
from simulators.coil_output import AmplifierModel
from simulators.daqmx_grpc.device import DeviceFault, SimulatedDaqmx
from simulators.twin.coils import CoilCurrents
from simulators.twin.twin import Twin


def fit_sine(times_s: NDArray[np.float64], values: NDArray[np.float64]) -> AxisSine:
    """The sinusoid a·sin(2πft + φ) + c through uniformly spaced samples (absolute time)."""
    if len(values) < 5 or np.ptp(values) < 1e-12:
        return AxisSine(0.0, 0.0, 0.0, float(np.mean(values)))
    stride = max(1, len(values) // 8)  # wider spacing: the recurrence is better conditioned
    left, mid, right = values[: -2 * stride], values[stride:-stride], values[2 * stride :]
    # v[n+s] + v[n-s] = 2 cos(ωsΔ) v[n] + 2 c (1 − cos(ωsΔ))
    design = np.column_stack([mid, np.ones_like(mid)])
    (two_cos, _), *_ = np.linalg.lstsq(design, left + right, rcond=None)
    step_s = (times_s[-1] - times_s[0]) / (len(times_s) - 1)
    omega = math.acos(float(np.clip(two_cos / 2.0, -1.0, 1.0))) / (stride * step_s)
    basis = np.column_stack(
        [np.sin(omega * times_s), np.cos(omega * times_s), np.ones_like(times_s)]
    )
    (a, b, c), *_ = np.linalg.lstsq(basis, values, rcond=None)
    return AxisSine(
        float(math.hypot(a, b)), omega / (2 * math.pi), float(math.atan2(b, a)), float(c)
    )


class TwinFeed:
    def __init__(
        self,
        daqmx: SimulatedDaqmx,
        twin: Twin,
        channels: Sequence[str],
        amplifiers: Sequence[AmplifierModel],
        *,
        frame_period_s: float,
        block_s: float = 0.01,
        faults: Sequence[tuple[float, DeviceFault, str, float]] = (),
    ) -> None:
        self.daqmx = daqmx
        self.twin = twin
        self.channels = list(channels)
        self.amplifiers = list(amplifiers)
        self.frame_period_s = frame_period_s
        self.block_s = block_s
        self.faults = sorted(faults, key=lambda f: f[0])
        self.clipped = False
        self._axes = [AxisSine() for _ in self.channels]  # what each amplifier is fed now
        self._pending: list[tuple[float, float, NDArray[np.float64]]] = []  # unfitted blocks
        daqmx.listeners.append(self._played)

    def before_frame(self, start_s: float) -> None:
        end_s = start_s + self.frame_period_s
        while self.faults and self.faults[0][0] <= end_s:
            _, fault, channel, value_v = self.faults.pop(0)
            device = self.channels[0].split("/")[0]
            self.daqmx.inject(fault, device, channel=channel, value_v=value_v)
        self.daqmx.advance_to(end_s)
        self._flush()

    def _played(
        self, physical: list[str], first_s: float, rate_hz: float, block: NDArray[np.float64]
    ) -> None:
        columns = [physical.index(c) if c in physical else -1 for c in self.channels]
        if all(k < 0 for k in columns):
            return
        if rate_hz == 0.0:  # set on demand, or an idle value: constant from now on
            self._flush()
            for axis, k in enumerate(columns):
                if k >= 0:
                    self._axes[axis] = AxisSine(0.0, 0.0, 0.0, float(block[-1, k]))
            self._schedule(first_s)
            return
        full = np.column_stack(
            [block[:, k] if k >= 0 else np.full(len(block), np.nan) for k in columns]
        )
        self._pending.append((first_s, rate_hz, full))
        if sum(len(b) for _, _, b in self._pending) >= round(self.block_s * rate_hz):
            self._flush()

    def _flush(self) -> None:
        """Fit what has played since the last fit, and hand it to the twin."""
        if not self._pending:
            return
        first_s, rate_hz, _ = self._pending[0]
        samples = np.concatenate([b for _, _, b in self._pending])
        self._pending = []
        times_s = first_s + np.arange(len(samples)) / rate_hz
        for axis in range(len(self.channels)):
            column = samples[:, axis]
            if not np.isnan(column).any():
                self._axes[axis] = fit_sine(times_s, column)
        self._schedule(first_s)

    def _schedule(self, at_s: float) -> None:
        rows = []
        for axis, amplifier in zip(self._axes, self.amplifiers, strict=True):
            current, lag, dc, clipped = amplifier.response(axis)
            self.clipped = self.clipped or clipped
            rows.append((current, axis.frequency_hz, axis.phase_rad - lag, dc))
        x, y, z = rows
        currents = CoilCurrents(*((x[i], y[i], z[i]) for i in range(4)))
        self.twin.set_coil_currents(currents, at_s=max(at_s, self.twin.time_s))
