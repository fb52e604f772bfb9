"""Stamped frames -> an MP4 that plays at the frames' own rate (for overlays people watch)."""
from __future__ import annotations

from pathlib import Path
from typing import Sequence

import cv2
import numpy as np

FOURCC = 'mp4v'  # in every opencv-python wheel; no system ffmpeg needed
RATE_FRAMES = 10  # frames buffered to find the stream's rate when none is given


class VideoError(ValueError):
    """A frame or output file the video writer cannot use."""


def check_video_path(path: Path) -> Path:
    """The output path, or VideoError naming it when it cannot be an MP4 written here."""
    path = Path(path)
    if path.suffix.lower() != '.mp4':
        raise VideoError(f'{path}: video output must end in .mp4')
    if not path.parent.is_dir():
        raise VideoError(f'{path}: folder {path.parent} does not exist')
    return path


def frame_rate_from_stamps(stamps_ns: Sequence[int]) -> float | None:
    """A stream's frame rate (Hz, 0.1 Hz steps, 1-120) from the smallest positive difference of
    its stamps: a skipped frame makes one difference larger, never smaller."""
    diffs = np.diff(np.sort(np.asarray(stamps_ns, dtype=np.int64)))
    diffs = diffs[diffs > 0]
    if len(diffs) == 0:
        return None
    return float(min(max(round(1e9 / float(diffs.min()), 1), 1.0), 120.0))


class StampedVideoWriter:
    """Writes BGR frames with their stamps; frames missing from the stream (a stage skipped
    them) are filled by repeating the previous one, so the video keeps real time.

    The frame rate is given, or found from the first RATE_FRAMES stamps (which are buffered
    until then). A gap longer than max_gap_s (a clock jump, a looped bag) is shown as a cut, not
    filled. close() must be called for a playable file.
    """

    def __init__(self, path: Path, fps: float | None = None, max_gap_s: float = 10.0) -> None:
        self.path = check_video_path(path)
        if fps is not None and not 1.0 <= fps <= 120.0:
            raise VideoError(f'{self.path}: frame rate {fps} Hz outside [1, 120]')
        if not max_gap_s >= 0.0:
            raise VideoError(f'{self.path}: max_gap_s must be >= 0, got {max_gap_s}')
        self.fps = fps
        self.max_gap_s = max_gap_s
        self.frames_written = 0
        self._writer: cv2.VideoWriter | None = None
        self._buffered: list[tuple[int, np.ndarray]] = []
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
        latest = self._buffered[-1][0] if self._buffered else self._last_stamp_ns
        if latest is not None and stamp_ns <= latest:
            return  # out of order or repeated: a video cannot go back
        self._size = size
        if self._writer is None:
            self._buffered.append((stamp_ns, frame.copy()))
            if self.fps is None and len(self._buffered) < RATE_FRAMES:
                return
            self._flush_buffer()
            return
        self._append(stamp_ns, frame)

    def _flush_buffer(self) -> None:
        if self.fps is None:
            self.fps = frame_rate_from_stamps([s for s, _ in self._buffered]) or 10.0
        writer = cv2.VideoWriter(str(self.path), cv2.VideoWriter_fourcc(*FOURCC), self.fps,
                                 self._size)
        if not writer.isOpened():
            writer.release()
            raise VideoError(f'{self.path}: OpenCV cannot write {FOURCC} video here')
        self._writer = writer
        buffered, self._buffered = self._buffered, []
        for stamp_ns, frame in buffered:
            self._append(stamp_ns, frame)

    def _append(self, stamp_ns: int, frame: np.ndarray) -> None:
        if self._last_stamp_ns is not None:
            gap_s = (stamp_ns - self._last_stamp_ns) * 1e-9
            if gap_s <= self.max_gap_s:
                for _ in range(int(round(gap_s * self.fps)) - 1):
                    self._writer.write(self._last_frame)
                    self.frames_written += 1
        self._writer.write(frame)
        self.frames_written += 1
        self._last_frame = frame.copy()
        self._last_stamp_ns = stamp_ns

    def close(self) -> int:
        """Finish the file (frames still buffered are written first). Returns frames written."""
        if self._writer is None and self._buffered:
            self._flush_buffer()
        if self._writer is not None:
            self._writer.release()
            self._writer = None
        return self.frames_written
