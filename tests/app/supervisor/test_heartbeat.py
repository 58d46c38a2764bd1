"""The heartbeat's judgement, on a real pipe with the supervisor's clock given: nothing before
the hello, a silence longer than the limit the rig's instruments ride through, an engine that
stopped stepping after its timeout, and after STOPPING only the stop's own deadline; the
longest gap between beats is kept for the verdict."""

import os

import pytest

from app.supervisor.heartbeat import HeartbeatLimit, HeartbeatMonitor, HeartbeatSender


class Ticks:
    """A sender's clock that moves 10 ms each time it is read: every beat is sent."""

    def __init__(self):
        self.now_s = 0.0

    def __call__(self):
        self.now_s += 0.01
        return self.now_s


@pytest.fixture
def pipe():
    read_end, write_end = os.pipe()
    yield HeartbeatSender(write_end, clock=Ticks()), read_end
    os.close(read_end)
    os.close(write_end)


def deliver(monitor: HeartbeatMonitor, read_end: int, now_s: float) -> None:
    monitor.receive(os.read(read_end, 65536), now_s)


def test_the_limit_is_what_the_instruments_ride_through_within_100_to_500_ms():
    default = HeartbeatLimit.of(coil_buffer_s=0.030, camera_buffer_frames=10, fps=30.0)
    assert default.limit_s == pytest.approx(10 / 30)  # the camera's ten buffers at 30 fps
    assert "333 ms: the longer" in default.reason
    supervised = HeartbeatLimit.of(0.080, 10, 143.0)  # the NI output 2 × 40 ms ahead
    assert supervised.limit_s == pytest.approx(0.100)  # 70 ms of frames: the floor
    assert "never under 100 ms" in supervised.reason
    slow = HeartbeatLimit.of(0.030, 10, 2.0)  # 5 s of frames at 2 fps
    assert slow.limit_s == pytest.approx(0.500)  # safe within 1 s all the same
    assert "never over 500 ms" in slow.reason


def test_nothing_is_judged_before_the_hello(pipe):
    sender, read_end = pipe
    monitor = HeartbeatMonitor(engine_timeout_s=0.5, stop_timeout_s=4.5)
    sender.beat()
    deliver(monitor, read_end, 0.0)
    assert monitor.judge(100.0) is None  # the rig is being assembled: the twin compiles


def test_a_silent_coil_stream_is_a_hang_and_the_longest_gap_is_kept(pipe):
    sender, read_end = pipe
    monitor = HeartbeatMonitor(engine_timeout_s=0.5, stop_timeout_s=4.5)
    sender.hello(0.150)
    deliver(monitor, read_end, 10.0)
    for now_s in (10.02, 10.06, 10.07):
        sender.beat()
        deliver(monitor, read_end, now_s)
    assert monitor.longest_gap_s == pytest.approx(0.04)
    assert monitor.judge(10.219) is None
    cause = monitor.judge(10.221)
    assert cause is not None
    assert "no heartbeat" in cause
    assert "150 ms" in cause


def test_beats_without_engine_steps_are_a_hang_once_the_engine_has_stepped(pipe):
    sender, read_end = pipe
    monitor = HeartbeatMonitor(engine_timeout_s=0.5, stop_timeout_s=4.5)
    steps = 0
    sender.engine_steps = lambda: steps
    sender.hello(0.030)
    deliver(monitor, read_end, 0.0)
    for k in range(1, 20):  # the first step compiles for 1.9 s: steps still 0, not armed
        sender.beat()
        deliver(monitor, read_end, 0.1 * k)
        assert monitor.judge(0.1 * k) is None
    steps = 1
    for k in range(20, 30):  # the coil stream goes on, the engine is stuck at step 1
        sender.beat()
        deliver(monitor, read_end, 0.1 * k)
    assert monitor.judge(2.4) is None  # moved at 2.0 s
    cause = monitor.judge(2.9)
    assert cause is not None
    assert "has not stepped" in cause


def test_after_stopping_only_the_stop_deadline_counts(pipe):
    sender, read_end = pipe
    monitor = HeartbeatMonitor(engine_timeout_s=0.5, stop_timeout_s=4.5)
    sender.hello(0.030)
    deliver(monitor, read_end, 0.0)
    sender.stopping()
    sender.beat()  # not sent any more
    deliver(monitor, read_end, 0.01)
    assert monitor.judge(4.5) is None  # silent, but stopping in order
    cause = monitor.judge(4.52)
    assert cause is not None
    assert "did not stop within 4.5 s" in cause


def test_a_full_pipe_drops_beats_and_never_blocks_the_rig(pipe):
    sender, read_end = pipe
    for _ in range(10_000):  # 160 kB: more than a pipe holds
        sender.beat()
    data = os.read(read_end, 1 << 20)
    assert len(data) % 16 == 0
    assert 0 < len(data) < 160_000
