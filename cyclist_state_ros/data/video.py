"""Stamped frames -> an MP4 that plays at the frames' own rate (for overlays people watch)."""
from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

FOURCC = 'mp4v'  # in every opencv-python wheel; no system ffmpeg needed


class VideoError(ValueError):
    """A frame or output file the video writer cannot use."""


class StampedVideoWriter:
    """Writes BGR frames with their stamps; frames missing from the stream (a stage skipped
    them) are filled by repeating the previous one, so the video keeps real time.

    The frame rate is taken from the first two stamps (the stream's own rate), so the file is
    opened on the second frame. close() must be called for a playable file.
    """

    def __init__(self, path: Path, max_fill_frames: int = 50) -> None:
        self.path = Path(path)
        if self.path.suffix.lower() != '.mp4':
            raise VideoError(f'{self.path}: video output must end in .mp4')
        if not self.path.parent.is_dir():
            raise VideoError(f'{self.path}: folder {self.path.parent} does not exist')
        self.max_fill_frames = max_fill_frames
        self.frames_written = 0
        self.fps: float | None = None
        self._writer: cv2.VideoWriter | None = None
        self._first: tuple[int, np.ndarray] | None = None
        self._last_stamp_ns: int | None = None
        self._last_frame: np.ndarray | None = None
        self._size: tuple[int, int] | None = None

    def add(self, stamp_ns: int, frame: np.ndarray) -> None:
        if frame.ndim != 3 or frame.shape[2] != 3 or frame.dtype != np.uint8:
            raise VideoError(f'{self.path}: frame must be HxWx3 uint8 BGR, got {frame.shape} '
                             f'{frame.dtype}')
        size = (frame.shape[1], frame.shape[0])
        if self._size is not None and size != self._size:
            raise VideoError(f'{self.path}: frame size changed from {self._size[0]}x'
                             f'{self._size[1]} to {size[0]}x{size[1]}')
        self._size = size
        if self._last_stamp_ns is not None and stamp_ns <= self._last_stamp_ns:
            return  # out of order or repeated: a video cannot go back
        if self._writer is None:
            if self._first is None:
                self._first = (stamp_ns, frame.copy())
                self._last_stamp_ns = stamp_ns
                return
            self._open(stamp_ns - self._first[0])
            self._write(self._first[1])
            self._last_frame = self._first[1]
            self._first = None
        period_ns = 1e9 / self.fps
        missing = int(round((stamp_ns - self._last_stamp_ns) / period_ns)) - 1
        for _ in range(min(max(missing, 0), self.max_fill_frames)):
            self._write(self._last_frame)
        self._write(frame)
        self._last_frame = frame.copy()
        self._last_stamp_ns = stamp_ns

    def _open(self, first_period_ns: int) -> None:
        self.fps = float(min(max(round(1e9 / first_period_ns, 1), 1.0), 120.0))
        self._writer = cv2.VideoWriter(str(self.path), cv2.VideoWriter_fourcc(*FOURCC), self.fps,
                                       self._size)
        if not self._writer.isOpened():
            raise VideoError(f'{self.path}: OpenCV cannot write {FOURCC} video here')

    def _write(self, frame: np.ndarray) -> None:
        self._writer.write(frame)
        self.frames_written += 1

    def close(self) -> int:
        """Finish the file; a single frame becomes a one-frame 10 Hz video. Returns frames."""
        if self._writer is None and self._first is not None:
            self._open(100_000_000)
            self._write(self._first[1])
            self._first = None
        if self._writer is not None:
            self._writer.release()
            self._writer = None
        return self.frames_written
