"""Offscreen episode video: H.264 mp4 at 30 fps, real-time playback, through imageio-ffmpeg."""

from __future__ import annotations

from pathlib import Path

import imageio.v2 as imageio
import numpy as np

VIDEO_FPS = 30


class VideoRecorder:
    """Collects frames sampled at the traffic rate and writes them at 30 fps in real time.

    A frame stands for the world at its time stamp; each video frame shows the
    latest world frame at or before its own time, so the playback runs at real
    speed whatever the traffic rate.
    """

    def __init__(self, path: Path, source_hz: float):
        self.path = Path(path)
        self.source_hz = source_hz
        self._writer = None
        self._written = 0
        self._last = None

    def add(self, frame: np.ndarray, time_s: float) -> None:
        if self._writer is None:
            self._writer = imageio.get_writer(
                self.path, fps=VIDEO_FPS, codec="libx264", macro_block_size=1, pixelformat="yuv420p", quality=7
            )
        self._last = frame
        while self._written / VIDEO_FPS <= time_s + 1e-9:
            self._writer.append_data(frame)
            self._written += 1

    def close(self) -> None:
        if self._writer is not None:
            self._writer.close()
            self._writer = None

    @property
    def frames_written(self) -> int:
        return self._written
