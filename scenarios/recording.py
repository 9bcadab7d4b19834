"""Offscreen episode video: H.264 mp4 at 30 fps, real-time playback, through imageio-ffmpeg."""

from __future__ import annotations

from pathlib import Path

import imageio.v2 as imageio
import numpy as np
import pygame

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


REFERENCE_COLOR, DRIVEN_COLOR = (40, 110, 255), (0, 170, 0)


def draw_overlay(surface, to_pixel, overlay) -> None:
    """Reference path, driven path and the HUD box on a pygame surface.

    `to_pixel(x, y)` maps the road frame to the surface's pixels.
    """
    for path, color in ((overlay.reference_path, REFERENCE_COLOR), (overlay.driven_path, DRIVEN_COLOR)):
        if len(path) > 1:
            pygame.draw.lines(surface, color, False, [to_pixel(x, y) for x, y in path], 2)
    if not pygame.font.get_init():
        pygame.font.init()
    font = pygame.font.Font(None, 20)
    box = pygame.Surface((250, 16 * len(overlay.hud) + 8), pygame.SRCALPHA)
    box.fill((255, 255, 255, 200))
    for i, line in enumerate(overlay.hud):
        box.blit(font.render(line, True, (10, 10, 10)), (6, 4 + 16 * i))
    surface.blit(box, (8, 8))
