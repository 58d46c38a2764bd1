"""Runs' video: the two codecs read back against the frames written, and a writer that falls
behind the camera, on the wall clock (images dropped, counted and told, no row lost) and in
virtual time (the engine waits, nothing dropped)."""

import csv
import json
import time

import cv2
import numpy as np
import pytest

from app.loop.field import FieldCommand
from app.loop.modes import Mode
from app.loop.telemetry import Snapshot
from app.records.catalog import Catalog
from app.records.disk import DataDisk
from app.records.recording import Recorder, Run, VideoSettings
from drivers.base import CoilWaveform
from tests.servers import REALTIME

FPS = 30.0


def frames(count: int, seed: int = 0) -> list[np.ndarray]:
    """A dark blob on the plexiglass' grey, with the sensor's noise (σ 3 grey levels)."""
    rng = np.random.default_rng(seed)
    scene = np.full((740, 576), 235.0)
    scene[300:340, 200:380] = 40.0
    return [np.clip(np.rint(scene + rng.normal(0, 3, scene.shape)), 0, 255).astype(np.uint8)
            for _ in range(count)]  # fmt: skip


def snapshot(number: int, image: np.ndarray) -> Snapshot:
    return Snapshot(
        frame=number, time_s=number / FPS, mode=Mode.START, estimate=None, target_mm=None,
        threshold_mm=None, error_mm=None, field_command=FieldCommand(),
        coil_waveform=CoilWaveform(), coil_current_amplitude_a=(0.0, 0.0, 0.0), transducer=None,
        fault=None, loop_latency_s=0.0, coil_latency_s=0.032, image=image,
    )  # fmt: skip


def record(tmp_path, images, video: VideoSettings):
    """The images as one run; its directory."""
    recorder = Recorder(
        tmp_path, Catalog(tmp_path / "catalog.sqlite"), {}, video, DataDisk(tmp_path, 0),
        on_failure=lambda cause: None,
    )  # fmt: skip
    recorder.request_start()
    for number, image in enumerate(images):
        recorder(snapshot(number, image))
    recorder.close()
    (directory,) = (tmp_path / "runs").iterdir()
    return directory


def read_video(directory) -> list[np.ndarray]:
    images = []
    for segment in sorted((directory / "video").glob("segment-*.avi")):
        capture = cv2.VideoCapture(str(segment))
        while (got := capture.read())[0]:
            images.append(cv2.cvtColor(got[1], cv2.COLOR_BGR2GRAY))
    return images


def rows(directory) -> list[dict[str, str]]:
    with (directory / "telemetry.csv").open(newline="") as table:
        return list(csv.DictReader(table))


def test_ffv1_is_lossless_and_mjpg_near_lossless_in_less_room(tmp_path):
    written = frames(90)  # 3 s: two segments
    every = {"keep_every_frame": True}  # written faster than the camera: none may be dropped
    lossless = record(tmp_path / "ffv1", written, VideoSettings(FPS, codec="ffv1", **every))
    jpeg = record(tmp_path / "mjpg", written, VideoSettings(FPS, codec="mjpg", quality=95, **every))
    assert all(np.array_equal(a, b) for a, b in zip(read_video(lossless), written, strict=True))
    errors = np.array(read_video(jpeg), float) - np.array(written, float)
    assert np.sqrt(np.mean(errors**2)) < 2.0  # grey levels: under the sensor's own σ of 3
    assert np.abs(errors).max() <= 12

    def size(directory):
        return sum(p.stat().st_size for p in (directory / "video").iterdir())

    assert size(jpeg) < 0.65 * size(lossless)
    header = json.loads((jpeg / "run.json").read_text())
    assert header["video"] == {"codec": "mjpg", "quality": 95}
    assert (header["video_frames"], header["video_frames_dropped"]) == (90, 0)
    assert [r["video_frame"] for r in rows(jpeg)] == [str(k) for k in range(90)]


@pytest.fixture
def slow_encoder(monkeypatch):
    """An encoder three times slower than the camera's frame period."""
    encode = Run._video

    def slow(run, image):
        time.sleep(3 / FPS)
        encode(run, image)

    monkeypatch.setattr(Run, "_video", slow)


@REALTIME
def test_on_the_wall_clock_a_writer_behind_drops_images_and_keeps_every_row(tmp_path, slow_encoder):
    video = VideoSettings(FPS, codec="mjpg", backlog_s=0.1)  # 3 frames may wait
    recorder_frames = 40
    directory = record(tmp_path, frames(recorder_frames), video)
    header = json.loads((directory / "run.json").read_text())
    table = rows(directory)
    assert len(table) == recorder_frames
    kept, dropped = header["video_frames"], header["video_frames_dropped"]
    assert dropped > recorder_frames // 2
    assert kept + dropped == recorder_frames
    in_video = [int(r["video_frame"]) for r in table if r["video_frame"]]
    assert in_video == list(range(kept)) == list(range(len(read_video(directory))))
    events = [json.loads(line) for line in (directory / "events.jsonl").read_text().splitlines()]
    assert any(e["kind"] == "video_frames_dropped" for e in events)


def test_in_virtual_time_the_engine_waits_for_the_writer(tmp_path, slow_encoder):
    video = VideoSettings(FPS, codec="mjpg", backlog_s=0.1, keep_every_frame=True)
    directory = record(tmp_path, frames(20), video)
    header = json.loads((directory / "run.json").read_text())
    assert (header["video_frames"], header["video_frames_dropped"]) == (20, 0)
