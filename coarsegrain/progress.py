"""Progress of a run's reading on stderr: ``coarsegrain: N frames, P% read``.

The fraction read counts the run's atom dumps file by file and, within a file, by its bytes
(``Frame.read_fraction``), so it is right both for one file of many frames and for many files of
one frame each (the DEM runner's). A line is written about every 5 % and at the end: on a
terminal each one over the last (carriage return), elsewhere (a log file) one per line.
"""

from __future__ import annotations

import sys
from collections.abc import Iterable, Iterator, Sequence
from pathlib import Path

from .readers import Frame

STEP_PERCENT = 5


class ReadProgress:
    """:meth:`track` a run's (atoms, contacts) frames; or ``update(frames done, last atom
    frame)`` after each frame and ``close()`` at the end (or on an error: it ends the line).
    Writes nothing when not ``enabled``."""

    def __init__(self, atom_files: Sequence[Path], enabled: bool = True, stream=None):
        self.index = {str(p): i for i, p in enumerate(atom_files)}
        self.files = max(1, len(atom_files))
        self.enabled = enabled
        self.stream = sys.stderr if stream is None else stream
        self.shown = -STEP_PERCENT  # the last percentage written
        self.open = False  # a line written without its newline yet
        isatty = getattr(self.stream, "isatty", None)
        self.overwrite = bool(isatty and isatty())  # a terminal: each line over the last

    def fraction(self, frame: Frame) -> float | None:
        """Of the run's atom dumps read once ``frame`` was (None: not known)."""
        i = self.index.get(frame.source)
        if i is None or frame.read_fraction is None:
            return None
        return min(1.0, (i + frame.read_fraction) / self.files)

    def update(self, done: int, frame: Frame) -> None:
        if not self.enabled:
            return
        frac = self.fraction(frame)
        if frac is None:
            if done % 100 == 0:
                self._write(f"coarsegrain: {_frames(done)}")
            return
        percent = int(100 * frac)
        if percent >= self.shown + STEP_PERCENT or (percent == 100 and self.shown < 100):
            self.shown = percent
            self._write(f"coarsegrain: {_frames(done)}, {percent}% read")

    def track(self, frames: Iterable[tuple]) -> Iterator[tuple]:
        """The (atoms, contacts) pairs of ``frames``, the progress shown as they pass; however
        the loop ends, the line is ended and ``frames`` closed (a reading thread stopped)."""
        try:
            for done, pair in enumerate(frames, 1):
                yield pair
                self.update(done, pair[0])
        finally:
            self.close()
            close = getattr(frames, "close", None)
            if close is not None:
                close()

    def close(self) -> None:
        if self.open:
            self.stream.write("\n")
            self.stream.flush()
            self.open = False

    def _write(self, text: str) -> None:
        if self.overwrite:
            self.stream.write("\r" + text)
            self.open = True
        else:
            self.stream.write(text + "\n")
        self.stream.flush()


def _frames(n: int) -> str:
    return f"{n} frame" if n == 1 else f"{n} frames"
