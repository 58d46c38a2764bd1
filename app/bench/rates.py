"""The closed loop at the camera's rates on the wall clock, recording as the server does.

The thesis rig (`presets/rigs/thesis-rig.toml`: the acA2440-75um read out on the lab's 576 × 740
views, its video JPEGs at quality 95) hovering in START at 30, 75 and 143 fps, each for a
while, with a run recorded throughout:

- `loop_latency_p99_ms_<rate>`: frame in hand → coils written;
- `frames_dropped_<rate>`: frames the camera lost because the loop fell more than its ten
  buffers behind;
- `video_frames_dropped_<rate>`: images the recorder could not keep up with (their rows kept);
- `recording_mb_per_s_<rate>`: what the run puts on disk (video and table).
"""

from __future__ import annotations

import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from app.config import load_config
from app.loop.clock import WallClock
from app.loop.commands import Start
from app.loop.engine import Engine
from app.records.catalog import Catalog
from app.records.disk import DataDisk
from app.records.recording import Recorder, VideoSettings, run_header
from app.rig import assemble

THESIS_RIG = Path(__file__).resolve().parents[2] / "presets" / "rigs" / "thesis-rig.toml"
RATES_FPS = (30.0, 75.0, 143.0)


def at_rate(fps: float, seconds: float) -> dict[str, float]:
    preset = load_config(THESIS_RIG)
    config = preset.model_copy(update={"camera": preset.camera.model_copy(update={"fps": fps})})
    suffix = f"_{fps:g}fps"
    with tempfile.TemporaryDirectory(prefix="helixlab-bench-rates-") as scratch:
        root = Path(scratch)
        recorder = Recorder(
            root, Catalog(root / "catalog.sqlite"), run_header(config),
            VideoSettings.of(config, keep_every_frame=False), DataDisk(root, 0),
            on_failure=lambda cause: None,
        )  # fmt: skip
        with assemble(config, pace=WallClock()) as rig:
            engine = Engine(rig)
            engine.subscribe(recorder)
            engine.submit(Start())
            engine.step()  # the first frame: tracking starts with a whole-region search
            recorder.request_start()
            latencies_s = []
            numbers = []
            for _ in range(round(seconds * fps)):
                snapshot = engine.step()
                latencies_s.append(snapshot.loop_latency_s)
                numbers.append(snapshot.frame)
        recorder.close()
        (run,) = (root / "runs").iterdir()
        stored_bytes = sum(p.stat().st_size for p in run.rglob("*") if p.is_file())
    frames_lost = int(np.sum(np.diff(numbers) - 1))
    return {
        f"loop_latency_p50_ms{suffix}": float(np.percentile(latencies_s, 50)) * 1e3,
        f"loop_latency_p99_ms{suffix}": float(np.percentile(latencies_s, 99)) * 1e3,
        f"frames_dropped{suffix}": frames_lost,
        f"video_frames_dropped{suffix}": recorder.video_frames_dropped,
        f"recording_mb_per_s{suffix}": stored_bytes / seconds / 1e6,
    }


def rate_benchmarks(seconds_at_143_fps: float, seconds_below: float) -> dict[str, Any]:
    results: dict[str, Any] = {"rates_video_codec": load_config(THESIS_RIG).server.video_codec}
    for fps in RATES_FPS:
        results.update(at_rate(fps, seconds_at_143_fps if fps == max(RATES_FPS) else seconds_below))
    return results
