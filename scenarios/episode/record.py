"""Episode outputs: the record (episode.npz), the summary (summary.json) and the video (episode.mp4)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from swerve.common import jsonio

VIDEO_FPS = 30


class VideoRecorder:
    """Collects frames sampled at the traffic rate and writes them at 30 fps in real time.

    A frame stands for the world at its time stamp; each video frame (at j / 30 s)
    shows the latest world frame at or before its own time, so the playback runs
    at real speed whatever the traffic rate. The first frame should be t = 0.

    Encoding costs the episode little: ffmpeg (the imageio-ffmpeg binary) runs
    H.264 with x264's "ultrafast" preset on one thread (about 2 ms of its own
    CPU a 960 x 368 video frame, against 6.5 ms for the default "medium"; flat
    drawings lose little to it), in its own process group (Ctrl-C leaves it to
    finish the file), and a writer thread feeds its pipe, so `add` only queues
    the frame (up to QUEUE_FRAMES ahead, then it waits for ffmpeg). A read-only
    frame (the renderers' are) is queued as it is, any other one copied.
    """

    QUEUE_FRAMES = 16
    CRF = 18  # x264 constant rate factor: 0 lossless, 23 x264's default
    PRESET = "ultrafast"

    def __init__(self, path: Path, source_hz: float):
        self.path = Path(path)
        self.source_hz = source_hz
        self._process = None
        self._queue = None
        self._thread = None
        self._error = None
        self._shape = None
        self._written = 0
        self._last = None
        self._last_time = 0.0

    def _start(self, shape) -> None:
        import queue
        import subprocess
        import sys
        import threading

        import imageio_ffmpeg

        height, width = shape[:2]
        command = [
            imageio_ffmpeg.get_ffmpeg_exe(),
            "-y",
            "-loglevel",
            "error",
            "-f",
            "rawvideo",
            "-pix_fmt",
            "rgb24",
            "-s",
            f"{width}x{height}",
            "-r",
            str(VIDEO_FPS),
            "-i",
            "-",
            "-an",
            "-c:v",
            "libx264",
            "-preset",
            self.PRESET,
            "-crf",
            str(self.CRF),
            "-threads",
            "1",
            "-pix_fmt",
            "yuv420p",
            str(self.path),
        ]
        group = {"creationflags": 0x00000200} if sys.platform.startswith("win") else {"process_group": 0}
        self._process = subprocess.Popen(command, stdin=subprocess.PIPE, stdout=subprocess.DEVNULL, **group)
        try:  # Linux: a pipe that holds a whole frame, so a write is one copy rather than 16 waits
            import fcntl

            fcntl.fcntl(self._process.stdin.fileno(), fcntl.F_SETPIPE_SZ, min(height * width * 3, 1 << 20))
        except (ImportError, AttributeError, OSError):
            pass
        self._shape = tuple(shape)
        self._queue = queue.Queue(self.QUEUE_FRAMES)
        self._thread = threading.Thread(target=self._pump, name=f"video {self.path.name}", daemon=True)
        self._thread.start()

    def _pump(self) -> None:
        """The writer thread: frames from the queue into ffmpeg's pipe until None."""
        stdin = self._process.stdin
        try:
            while (frame := self._queue.get()) is not None:
                stdin.write(frame)
        except BaseException as error:  # ffmpeg went away: keep draining, so that no add() waits forever
            self._error = error
            while self._queue.get() is not None:
                pass

    def _put(self, frame) -> None:
        if self._error is not None:
            raise RuntimeError(f"ffmpeg stopped taking frames for {self.path}: {self._error}")
        self._queue.put(frame)

    def add(self, frame: np.ndarray, time_s: float) -> None:
        frame = np.asarray(frame)
        if frame.dtype != np.uint8 or frame.ndim != 3 or frame.shape[2] != 3:
            raise ValueError(f"a video frame is (H, W, 3) uint8, got {frame.shape} {frame.dtype}")
        if self._process is None:
            self._start(frame.shape)
        elif frame.shape != self._shape:
            raise ValueError(f"video frames must keep their size {self._shape}, got {frame.shape}")
        if frame.flags.writeable or not frame.flags.c_contiguous:
            frame = np.array(frame, order="C")  # the caller may draw over its array before the writer reads it
        while self._last is not None and self._written / VIDEO_FPS < time_s - 1e-9:
            self._put(self._last)
            self._written += 1
        self._last, self._last_time = frame, time_s

    def close(self) -> None:
        if self._process is None:
            return
        try:
            while self._written / VIDEO_FPS <= self._last_time + 1e-9:
                self._put(self._last)
                self._written += 1
        finally:
            self._queue.put(None)
            self._thread.join()
            try:
                self._process.stdin.close()
            except OSError:
                pass
            code = self._process.wait()
            self._process = None
        if self._error is not None or code != 0:
            raise RuntimeError(f"ffmpeg could not write {self.path} (exit status {code}): {self._error}")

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
