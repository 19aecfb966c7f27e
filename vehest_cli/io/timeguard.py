"""Time stamps nobody vouches for: one wild frame must not size the trip's grid.

Loggers' clocks jump (a GNSS sync, a battery swap) and single frames carry garbage times (a
flipped bit, a bad RTC read).  The aligner allocates the output grid from the times it sees,
so a frame 78 hours late would make every channel 28 million rows long.  ``TimeGuard`` looks
at frames in arrival order, before anything is aligned:

* an **outlier** run: frames that leave the time line by more than ``jump_ns`` and come back
  within ``max_run`` frames (``|t[i] - t[i-1]| > jump_ns`` there and back) are dropped and
  counted;
* a **jump**: a departure that does not come back is a new time base.  The frames before it
  are the trip; the frames after it are dropped and counted, and the warning says where the
  jump is and how large, so the user can split the log there.

``jump_ns`` defaults to 10 minutes: more than any gap between consecutive frames of a live bus
(a log whose bus falls silent for longer than that and resumes is a split, and said so).
Frames near the end of a batch whose fate is not yet known wait for the next batch.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

JUMP_NS = 600 * 10**9
MAX_RUN = 1000  # an outlier run is at most this many frames; longer is a jump


@dataclass
class TimeGuard:
    jump_ns: int = JUMP_NS
    max_run: int = MAX_RUN
    last_ns: int | None = None  # the last accepted time
    outliers: int = 0
    after_jump: int = 0
    jump: tuple[int, int] | None = None  # (accepted frames before it, size in ns)
    accepted: int = 0
    examples: list[int] = field(default_factory=list)  # a few outlier times, for the warning

    def keep(self, t_ns: np.ndarray, final: bool = False) -> tuple[np.ndarray, int]:
        """``(mask of the frames to keep, how many trailing frames to hold back)`` for one
        batch in arrival order.  Held-back frames (at most ``max_run``) are undecided: the
        caller passes them again, first in the next batch (or with ``final=True``)."""
        n = t_ns.size
        keep = np.zeros(n, bool)
        if n == 0:
            return keep, 0
        if self.jump is not None:  # everything after a jump is another time base
            self.after_jump += n
            return keep, 0
        t = t_ns.astype(np.int64)
        i, hold = 0, 0
        # the reference: the last accepted time; at the start, the median of the first frames
        # (so a wild first frame is an outlier, not the trip's time base)
        ref = self.last_ns if self.last_ns is not None else int(np.median(t[:64]))
        while i < n:
            # the next frame that leaves the time line (far from the last accepted time)
            far = np.abs(t[i:] - ref) > self.jump_ns
            if not far.any():
                keep[i:] = True
                ref = int(t[-1]) if n else ref
                break
            j = i + int(np.argmax(far))
            keep[i:j] = True
            if j > i:
                ref = int(t[j - 1])
            # does it come back within max_run frames?
            window = t[j:j + self.max_run + 1]
            back = np.abs(window - ref) <= self.jump_ns
            if back.any():
                k = j + int(np.argmax(back))
                self.outliers += k - j
                self.examples.extend(t[j:min(k, j + 3)].tolist()[: max(0, 3 - len(self.examples))])
                i = k
                continue
            if not final and n - j <= self.max_run:  # undecided: wait for more frames
                hold = n - j
                break
            self.jump = (self.accepted + int(keep.sum()), int(t[j] - ref))
            self.after_jump += n - j
            break
        self.accepted += int(keep.sum())
        if keep.any():
            self.last_ns = int(t[np.flatnonzero(keep)[-1]])
        return keep, hold

    def warnings(self, name: str) -> list[str]:
        out = []
        if self.outliers:
            ex = ", ".join(f"{v / 1e9:.3f} s" for v in self.examples)
            out.append(f"{name}: {self.outliers} frames with times far outside their neighbours' (more than "
                       f"{self.jump_ns / 60e9:g} min away; e.g. {ex} since the epoch) were left out")
        if self.jump is not None:
            before, size = self.jump
            out.append(f"{name}: the clock jumps by {size / 3.6e12:+.2f} h after frame {before}; the "
                       f"{self.after_jump} frames after the jump were left out (another time base: split the log "
                       "there to read them)")
        return out
