"""Episode outputs: the record (episode.npz), the summary (summary.json) and the video (episode.mp4)."""

from __future__ import annotations

from pathlib import Path

import imageio.v2 as imageio
import numpy as np

from swerve import jsonio

VIDEO_FPS = 30


class VideoRecorder:
    """Collects frames sampled at the traffic rate and writes them at 30 fps in real time.

    A frame stands for the world at its time stamp; each video frame (at j / 30 s)
    shows the latest world frame at or before its own time, so the playback runs
    at real speed whatever the traffic rate. The first frame should be t = 0.
    """

    def __init__(self, path: Path, source_hz: float):
        self.path = Path(path)
        self.source_hz = source_hz
        self._writer = None
        self._written = 0
        self._last = None
        self._last_time = 0.0

    def add(self, frame: np.ndarray, time_s: float) -> None:
        if self._writer is None:
            self._writer = imageio.get_writer(
                self.path, fps=VIDEO_FPS, codec="libx264", macro_block_size=1, pixelformat="yuv420p", quality=7
            )
        while self._last is not None and self._written / VIDEO_FPS < time_s - 1e-9:
            self._writer.append_data(self._last)
            self._written += 1
        self._last, self._last_time = frame, time_s

    def close(self) -> None:
        if self._writer is not None:
            while self._written / VIDEO_FPS <= self._last_time + 1e-9:
                self._writer.append_data(self._last)
                self._written += 1
            self._writer.close()
            self._writer = None

    @property
    def frames_written(self) -> int:
        return self._written




def write_episode(out_dir: Path, record: dict, events: list, summary: dict, identity: dict | None = None) -> None:
    """episode.npz (time series at the control rate; events and identity as JSON strings) and summary.json."""
    np.savez(
        out_dir / "episode.npz",
        t=record["t"],
        states=record["states"],
        commands=record["commands"],
        reference=record["reference"],
        plan=record["plan"].astype(str),
        events=np.array(jsonio.dumps(events, indent=None)),
        identity=np.array(jsonio.dumps(identity or {}, indent=None)),
    )
    (out_dir / "summary.json").write_text(jsonio.dumps(summary))
