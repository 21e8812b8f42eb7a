"""Bounded per-frame accumulators of profile.py: block sums filled in place, a capped series.

* :class:`FrameBlocks` keeps the block rule of :class:`.averaging.BlockSums` (blocks of
  ``block_len`` frames; at ``2 * max_blocks`` blocks neighbours merge and ``block_len`` doubles)
  but each frame is deposited straight into the current block's running sum (``target`` then
  ``commit``), a row of the slab of blocks (one preallocated allocation), zeroed just before its
  block's first frame (which brings it into the CPU caches); no per-frame array, no copies.
* :class:`FrameSeries` holds the small per-frame scalars for the autocorrelation time. Up to
  ``cap`` rows it is the plain series (identical results); beyond, neighbouring rows are averaged
  pairwise (stride doubles), so memory stays flat in the number of frames. tau_int is then the
  blocking estimate: var(mean of b frames) = 2 tau_b var(x) / b gives, with the strided series'
  own tau_s (in rows, 1/2 for independent rows), tau = b var_b tau_s / var(x); var(x) from
  running per-frame moments.
"""

from __future__ import annotations

import math

import numpy as np

from .averaging import MIN_BLOCKS, choose_block_length, integrated_autocorrelation_time


class FrameBlocks:
    def __init__(self, max_blocks: int = 32):
        self.max_blocks = max_blocks
        self.block_len = 1
        self.frames = 0
        self._slab: np.ndarray | None = None  # (2 max_blocks, ...): the complete blocks
        self._nblocks = 0
        self._current_n = 0

    @property
    def blocks(self) -> np.ndarray:
        return self._slab[: self._nblocks] if self._slab is not None else np.empty((0,))

    def target(self, shape) -> np.ndarray:
        """The array the next frame adds its deposits to (the current block's running sum).

        It is the slab row of the current block itself, zeroed just before its first frame:
        the zeroing brings it into the CPU caches, so the deposits, which land at random nodes,
        hit the cache (an untouched fresh row per frame made every one of them a miss, ~0.2 ms
        per frame and deposit loop at 3408 x 21 nodes x channels), and a complete block needs no
        copy (commit only counts)."""
        if self._slab is None:
            # one allocation for all blocks (huge pages where the system gives them)
            self._slab = np.empty((2 * self.max_blocks,) + tuple(shape))
            self._slab[0].fill(0.0)
        return self._slab[self._nblocks]

    def commit(self) -> None:
        """One frame has been added to ``target()``."""
        self.frames += 1
        self._current_n += 1
        if self._current_n == self.block_len:
            self._nblocks += 1
            self._current_n = 0
            if self._nblocks == 2 * self.max_blocks:
                s = self._slab
                for j in range(self.max_blocks):
                    np.add(s[2 * j], s[2 * j + 1], out=s[j])
                self._nblocks = self.max_blocks
                self.block_len *= 2
            self._slab[self._nblocks].fill(0.0)  # the next block's running sum

    @property
    def total(self) -> np.ndarray:
        return self._slab[: self._nblocks + 1].sum(axis=0)  # + the current block

    def mean(self) -> np.ndarray:
        return self.total / self.frames

    def block_means(self, frames_per_block: int) -> np.ndarray:
        """Means over consecutive complete blocks of ``frames_per_block`` frames (as
        :meth:`.averaging.BlockSums.block_means`)."""
        group = max(1, math.ceil(frames_per_block / self.block_len))
        n = self._nblocks // group
        shape = self._slab.shape[1:]
        if n == 0:
            return np.empty((0,) + shape)
        stacked = self._slab[: n * group]
        return stacked.reshape((n, group) + shape).sum(axis=1) / (group * self.block_len)


class FrameSeries:
    def __init__(self, cap: int = 1 << 16):
        self.cap = max(2, cap - cap % 2)
        self.stride = 1
        self._rows: np.ndarray | None = None
        self._n = 0  # complete rows
        self._part = None  # running sum of the row being filled (stride > 1)
        self._part_n = 0
        self._m1 = self._m2 = None  # running per-frame sums of x and x^2 (shifted by row 0)
        self._x0 = None

    def __len__(self) -> int:
        return self._n * self.stride + self._part_n

    def append(self, values) -> None:
        values = np.asarray(values, dtype=float)
        if self._rows is None:
            self._rows = np.empty((min(self.cap, 1024), values.size))
            self._x0 = values.copy()
            self._m1, self._m2 = np.zeros(values.size), np.zeros(values.size)
        dx = values - self._x0
        self._m1 += dx
        self._m2 += dx * dx
        if self.stride > 1:
            self._part = values.copy() if self._part is None else self._part + values
            self._part_n += 1
            if self._part_n < self.stride:
                return
            values, self._part, self._part_n = self._part / self.stride, None, 0
        if self._n == len(self._rows):
            if self._n < self.cap:
                grown = np.empty((min(self.cap, 2 * self._n), self._rows.shape[1]))
                grown[: self._n] = self._rows[: self._n]
                self._rows = grown
            else:  # full: average neighbouring rows, stride doubles
                half = self._n // 2
                self._rows[:half] = 0.5 * (self._rows[0:2 * half:2] + self._rows[1:2 * half:2])
                old = self.stride
                self._n, self.stride = half, 2 * old
                # the incoming row (a mean of ``old`` frames) starts the next row of the new stride
                self._part, self._part_n = values * old, old
                return
        self._rows[self._n] = values
        self._n += 1

    @property
    def rows(self) -> np.ndarray:
        return self._rows[: self._n]

    def block_length(self, frames: int) -> tuple[int, float, bool]:
        """choose_block_length of the per-frame series (scaled back when strided)."""
        if self.stride == 1:
            return choose_block_length(self.rows, frames)
        rows, b, nf = self.rows, self.stride, len(self)
        var_x = self._m2 / nf - (self._m1 / nf) ** 2
        tau = 0.5
        for i in range(rows.shape[1]):
            if var_x[i] <= 1e-300 * max(1.0, float(np.abs(rows[:, i]).max()) ** 2):
                continue
            tau = max(tau, b * float(rows[:, i].var()) / float(var_x[i])
                      * integrated_autocorrelation_time(rows[:, i]))
        length = max(1, math.ceil(3 * tau))
        enough = frames // length >= MIN_BLOCKS
        if not enough:
            length = max(1, frames // MIN_BLOCKS)
        return length, tau, enough
