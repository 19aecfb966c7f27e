"""Streaming alignment of irregular signal streams onto one uniform time grid.

Channels that share a time base (the signals of one CAN message on one bus, or the fields
of one MCAP topic) form a group.  Rows are pushed into a group as the reader produces them;
every so often (and at the end) the group turns what it holds into grid values and keeps
only the few rows later grid points still need.  Memory therefore stays bounded by the
output table, whatever the log's length.

For each channel of a group:

1. invalid samples (NaN: e.g. a multiplexed signal in another page) are dropped;
2. out-of-order rows are sorted (counted as a repair); equal timestamps are resolved by
   the ``duplicates`` policy (``keep_last``, ``mean``, or ``error``);
3. continuous channels sampled faster than 1.25 x the grid rate are anti-alias filtered:
   the samples are interpolated onto a fine uniform grid ``M = ceil(fs / f_grid)`` times
   the output grid (and aligned with it), then a symmetric (zero-phase) Kaiser-windowed
   sinc FIR, ``h[k] = w[k] * 2 fc/fs_fine * sinc(2 fc/fs_fine k)``, cut-off ``fc = 0.4 x``
   the grid rate, ``20 M + 1`` taps, Kaiser beta 8 (stop band about -80 dB), is evaluated
   at the fine samples that coincide with output grid points.  Each contiguous run is
   filtered separately, so a filter never crosses a gap.  Pure numpy: importing
   ``scipy.signal`` alone costs 0.75 s here, more than decoding a million frames;
4. continuous channels are linearly interpolated at the grid times; discrete ones (gear,
   brake, clutch, value-table signals) hold the last value;
5. grid points whose surrounding samples are further apart than the channel's gap, or outside
   the channel's time span, are NaN: gaps are never bridged silently.  A channel's gap is
   ``max_gap_s`` or ``GAP_PERIODS`` (2.5) of its own median interval, whichever is longer, so a
   1 Hz message beside 100 Hz ones is interpolated between its frames, not dropped.

Per-channel statistics (source rate, samples, gaps, repairs) go into the TripTable metadata.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np

from ..errors import TimestampError

PROCESS_ROWS = 65_536  # rows a group collects before it emits grid values (smaller: more of
# the aligning overlaps the read; 262,144 left most of a 1 M-frame log to the end, 0.23 s)


@lru_cache(maxsize=32)
def lowpass_fir(fs_hz: float, cutoff_hz: float, ratio: float) -> np.ndarray:
    """Kaiser-windowed sinc low-pass taps (odd length ``2*ceil(10*ratio)+1``, unit DC gain).
    Cached (read-only): every channel of every processed chunk asks for the same few (0.08 s
    of a 5 M-frame ingest when computed each time)."""
    half = int(np.ceil(10 * ratio))
    k = np.arange(-half, half + 1)
    wc = 2 * cutoff_hz / fs_hz
    h = wc * np.sinc(wc * k) * np.kaiser(k.size, 8.0)
    h = h / h.sum()
    h.setflags(write=False)
    return h


@dataclass
class Grid:
    """Output grid: ``T_k = t0_ns + round(k * 1e9 / rate_hz)``, k >= 0."""

    t0_ns: int
    rate_hz: float

    @property
    def step_ns(self) -> float:
        return 1e9 / self.rate_hz

    def times(self, k0: int, k1: int) -> np.ndarray:
        return self.t0_ns + np.round(np.arange(k0, k1) * self.step_ns).astype(np.int64)

    def ceil_index(self, t_ns: int) -> int:
        return max(0, math.ceil((t_ns - self.t0_ns) / self.step_ns - 1e-9))

    def floor_index(self, t_ns: int) -> int:
        return math.floor((t_ns - self.t0_ns) / self.step_ns + 1e-9)


@dataclass
class ChannelSpec:
    name: str
    kind: str = "continuous"  # or "discrete"
    unit: str = ""
    source: str = ""


@dataclass
class _ChannelState:
    spec: ChannelSpec
    chunks: list = field(default_factory=list)  # grid values 0..filled-1 in order, joined once by finish
    filled: int = 0  # grid points 0..filled-1 written (NaN where no data)
    k_done: int | None = None
    rate_hz: float = 0.0
    last_t: int | None = None
    samples: int = 0
    gaps: int = 0
    gap_s: float = 0.0
    longest_gap_s: float = 0.0
    nan_dropped: int = 0
    sorted: int = 0
    duplicates: int = 0
    before_start: int = 0

    def put(self, k0: int, values: np.ndarray) -> None:
        """Write grid values ``k0..`` (NaN over any points skipped before ``k0``).  The aligner
        writes in order, so the values are kept as chunks and joined once at the end: one copy
        of the column where growing it in place copied it about four times over (issue 18)."""
        values = np.asarray(values, np.float64)
        if k0 < self.filled:  # a rewrite of points already written: join, then overwrite in place
            col = self._joined()
            end = min(self.filled, k0 + values.size)
            col[k0:end] = values[:end - k0]
            values, k0 = values[end - k0:], end
        if k0 > self.filled:
            self.chunks.append(np.full(k0 - self.filled, np.nan))
        if values.size:
            self.chunks.append(values)
        self.filled = max(self.filled, k0 + values.size)

    def _joined(self) -> np.ndarray:
        """The chunks as one writable column (kept as the only chunk)."""
        col = self.chunks[0] if len(self.chunks) == 1 else np.concatenate([np.empty(0), *self.chunks])
        if not col.flags.writeable:
            col = col.copy()
        self.chunks = [col]
        return col

    def finish(self, n: int) -> np.ndarray:
        """The column on ``n`` grid points (NaN past the last value)."""
        if n > self.filled:
            self.put(n, np.empty(0))
        col = self._joined()[:n]
        self.chunks, self.filled = [], 0
        return col

    def stats(self) -> dict:
        return {"samples": self.samples, "rate_hz": round(self.rate_hz, 6), "gaps": self.gaps,
                "gap_s": round(self.gap_s, 6), "longest_gap_s": round(self.longest_gap_s, 6),
                "nan_dropped": self.nan_dropped, "sorted": self.sorted, "duplicates": self.duplicates,
                "before_start": self.before_start, "source": self.spec.source, "unit": self.spec.unit,
                "kind": self.spec.kind}


def resolve_duplicates(t: np.ndarray, v: np.ndarray, policy: str, name: str) -> tuple[np.ndarray, np.ndarray, int]:
    """Equal timestamps (``t`` sorted): keep the last, average, or raise ``TimestampError``."""
    if t.size < 2:
        return t, v, 0
    dup = np.r_[t[1:] == t[:-1], False]
    n_dup = int(dup.sum())
    if not n_dup:
        return t, v, 0
    if policy == "error":
        at = int(t[np.flatnonzero(dup)[0]])
        raise TimestampError(f"{name}: {n_dup} duplicated timestamps (first at {at} ns); set "
                             "resample.duplicates to keep_last or mean to repair")
    starts = np.flatnonzero(np.r_[True, ~dup[:-1]])
    if policy == "mean":
        v = np.add.reduceat(v, starts) / np.diff(np.r_[starts, v.size])
    else:
        v = v[np.r_[starts[1:], t.size] - 1]
    return t[starts], v, n_dup


class TimePlan:
    """Where grid points ``k0..k1-1`` fall among sorted sample times ``t``: computed once and
    shared by every channel of a group with the same valid samples."""

    def __init__(self, t: np.ndarray, grid: Grid, k0: int, k1: int, gap_ns: int):
        self.t, self.grid, self.k0, self.k1, self.gap_ns = t, grid, k0, k1, gap_ns
        g = grid.times(k0, k1)
        self.g = g
        inside = (g >= t[0]) & (g <= t[-1])
        # fractional sample position of each grid time: np.interp walks sorted inputs in
        # linear time (searchsorted would bisect each); times relative to t[0] keep the ns
        pos = np.interp((g - t[0]).astype(np.float64), (t - t[0]).astype(np.float64),
                        np.arange(t.size, dtype=np.float64))
        j = np.minimum(pos.astype(np.int64), t.size - 1)
        nxt = np.minimum(j + 1, t.size - 1)
        span = t[nxt] - t[j]
        self.ok = inside & ((span <= gap_ns) | (g == t[j]))
        self.j, self.nxt = j, nxt
        self.frac = pos - j
        self._fine: dict[int, list] = {}

    def linear(self, v: np.ndarray) -> np.ndarray:
        """Linear interpolation at the grid points (NaN where not ``ok``)."""
        vj = v[self.j]
        out = vj + self.frac * (v[self.nxt] - vj)
        out[~self.ok] = np.nan
        return out

    def hold(self, v: np.ndarray) -> np.ndarray:
        out = v[self.j].astype(np.float64)
        out[~self.ok] = np.nan
        return out

    def fine_runs(self, m: int, taps: int) -> list:
        """Per contiguous run: where its grid points start, fine-sample interpolation
        weights (the run's ends held over the FIR's half width), first FIR window, count."""
        if m in self._fine:
            return self._fine[m]
        t, grid = self.t, self.grid
        fine = grid.step_ns / m
        half = taps // 2
        runs = []
        breaks = np.flatnonzero(np.diff(t) > self.gap_ns) + 1
        for a, b in zip(np.r_[0, breaks], np.r_[breaks, t.size]):
            ta, tb = int(t[a]), int(t[b - 1])
            ka, kb = max(self.k0, grid.ceil_index(ta)), min(self.k1, grid.floor_index(tb) + 1)
            f0 = math.ceil((ta - grid.t0_ns) / fine - 1e-9)
            f1 = math.floor((tb - grid.t0_ns) / fine + 1e-9)
            if kb <= ka or f1 - f0 + 1 < taps:
                continue  # too short to filter: left to plain interpolation
            tt = t[a:b]
            # fine times relative to the run's first sample (float ns, exact enough)
            ft = float(grid.t0_ns - tt[0]) + np.arange(f0 - half, f1 + half + 1) * fine
            pos = np.interp(ft, (tt - tt[0]).astype(np.float64), np.arange(tt.size, dtype=np.float64))
            i = np.minimum(pos.astype(np.int64), tt.size - 1)  # ends held (interp clamps)
            i1 = np.minimum(i + 1, tt.size - 1)
            runs.append((ka - self.k0, a + i, a + i1, pos - i, ka * m - f0, kb - ka))
        self._fine[m] = runs
        return runs

    def antialiased(self, v: np.ndarray, src_hz: float) -> np.ndarray:
        """Step 3: FIR-filtered values at the grid points (NaN where a run is too short)."""
        m = int(math.ceil(src_hz / self.grid.rate_hz))
        h = lowpass_fir(self.grid.rate_hz * m, 0.4 * self.grid.rate_hz, m)
        out = np.full(self.g.size, np.nan)
        for lo, i0, i1, w, first, count in self.fine_runs(m, h.size):
            vi = v[i0]
            u = vi + w * (v[i1] - vi)
            windows = np.lib.stride_tricks.sliding_window_view(u, h.size)[first::m][:count]
            # only the windows centred on output grid points; einsum's sum-of-products loop takes
            # the strided (overlapping) windows directly, where matmul cannot hand them to BLAS
            # and falls back to a loop twice as slow (0.5 against 1.1 ms for 13,000 points, 101 taps)
            out[lo:lo + count] = np.einsum("ij,j->i", windows, h)
        return out

    def values(self, v: np.ndarray, kind: str, src_hz: float) -> np.ndarray:
        """Steps 3-5 for one channel's values at this plan's sample times."""
        if kind != "continuous":
            return self.hold(v)
        if src_hz > 1.25 * self.grid.rate_hz:
            filtered = self.antialiased(v, src_hz)
            filtered[~self.ok] = np.nan
            short = self.ok & np.isnan(filtered)  # runs too short to filter: interpolate
            if short.any():
                filtered[short] = self.linear(v)[short]
            return filtered
        return self.linear(v)


def _arrivals(nt: np.ndarray, last_t: int | None, gap_ns: int):
    """Arrival statistics of new sample times ``nt`` (arrival order) after ``last_t``:
    (out of order, gaps, gap seconds, longest gap seconds, latest time)."""
    if nt.size == 0:
        return 0, 0, 0.0, 0.0, None
    chain = nt if last_t is None else np.r_[last_t, nt]
    d = np.diff(chain)
    big = d > gap_ns
    longest = float(d.max()) / 1e9 if d.size else 0.0
    return int((d < 0).sum()), int(big.sum()), float(d[big].sum()) / 1e9, longest, int(nt.max())


GAP_PERIODS = 2.5  # a channel is missing when this many of its own intervals pass without a sample


class GroupAligner:
    """Channels sharing one time base; rows are pushed, grid values come out in chunks.

    ``decode(rows) -> {channel: float64 values}`` turns buffered rows (a dict of arrays,
    e.g. CAN payloads and lengths) into channel values; it runs when the group processes,
    so raw payloads, not decoded floats, are what the buffer holds.
    """

    def __init__(self, grid: Grid, specs: list[ChannelSpec], decode: Callable[[dict], dict[str, np.ndarray]],
                 max_gap_s: float, duplicates: str = "keep_last", process_rows: int = PROCESS_ROWS):
        self.grid = grid
        self.channels = {s.name: _ChannelState(s) for s in specs}
        self.decode = decode
        self.gap_ns = int(max_gap_s * 1e9)  # the floor: a gap is at least this long
        self.period_ns = 0.0  # the group's median interval, once known
        self.duplicates = duplicates
        self.process_rows = process_rows
        self._t: list[np.ndarray] = []
        self._rows: list[dict] = []
        self._n = 0
        self._ctx_t = np.empty(0, np.int64)
        self._ctx_rows: dict | None = None

    def _gap(self, st) -> int:
        """The gap for one channel [ns]: ``max_gap_s``, or ``GAP_PERIODS`` of the channel's own
        median interval when that is longer (a 1 Hz message is not missing between its frames;
        it is when ``GAP_PERIODS`` of them are missed)."""
        period = 1e9 / st.rate_hz if st.rate_hz else self.period_ns
        return int(max(self.gap_ns, GAP_PERIODS * period)) if period else self.gap_ns

    def push(self, t_ns: np.ndarray, rows: dict) -> None:
        self._t.append(t_ns)
        self._rows.append(rows)
        self._n += t_ns.size
        if self._n >= self.process_rows:
            self.process(final=False)

    def _collect(self) -> tuple[np.ndarray, dict, int]:
        parts_t = [self._ctx_t] + self._t
        parts_rows = ([self._ctx_rows] if self._ctx_rows is not None else []) + self._rows
        t = np.concatenate(parts_t)
        rows = {}
        for key in parts_rows[0]:
            arrays = [r[key] for r in parts_rows]
            if arrays[0].ndim == 2:
                width = max(a.shape[1] for a in arrays)
                arrays = [a if a.shape[1] == width else np.pad(a, ((0, 0), (0, width - a.shape[1])))
                          for a in arrays]
            rows[key] = np.concatenate(arrays)
        n_ctx = self._ctx_t.size
        self._t, self._rows, self._n = [], [], 0
        return t, rows, n_ctx

    def process(self, final: bool) -> None:
        if self._n == 0 and not final:
            return
        if self._n == 0 and self._ctx_rows is None:
            return
        t, rows, n_ctx = self._collect()
        if t.size == 0:
            return
        new_unsorted = t[n_ctx:]
        new_idx = slice(n_ctx, None)  # where this round's new rows are, in sorted order
        if t.size > 1 and np.any(t[1:] < t[:-1]):
            order = np.argsort(t, kind="stable")
            t = t[order]
            rows = {k: a[order] for k, a in rows.items()}
            new_idx = np.argsort(order)[n_ctx:]
        if not self.period_ns and t.size >= 2 and (t.size >= 16 or final):
            d = np.diff(t)
            d = d[d > 0]
            self.period_ns = float(np.median(d)) if d.size else 0.0
        values = self.decode(rows)
        keep_from = None
        plans: dict[tuple, TimePlan] = {}
        shared: dict[str, object] = {}  # work done once for channels valid on every row
        for name, st in self.channels.items():
            v = values[name]
            valid = ~np.isnan(v)
            all_valid = bool(valid.all())
            # statistics over the rows that are new this round
            if all_valid:
                st.samples += int(new_unsorted.size)
                if st.last_t is None or "arrivals" not in shared:
                    shared["arrivals"] = _arrivals(new_unsorted, st.last_t, self._gap(st))
                n_sorted, n_gaps, gap_s, longest, last = shared["arrivals"]
            else:
                new_valid = ~np.isnan(v[new_idx])
                st.nan_dropped += int((~new_valid).sum())
                nt = new_unsorted[new_valid]
                st.samples += int(nt.size)
                n_sorted, n_gaps, gap_s, longest, last = _arrivals(nt, st.last_t, self._gap(st))
            st.sorted += n_sorted
            st.gaps += n_gaps
            st.gap_s += gap_s
            st.longest_gap_s = max(st.longest_gap_s, longest)
            if last is not None:
                st.last_t = last if st.last_t is None else max(st.last_t, last)
            if all_valid:
                if "dedup" not in shared:
                    shared["dedup"] = bool(t.size > 1 and np.any(t[1:] == t[:-1]))
                if shared["dedup"]:
                    tc, vc, n_dup = resolve_duplicates(t, v, self.duplicates, name)
                else:
                    tc, vc, n_dup = t, v, 0
            else:
                tc, vc, n_dup = resolve_duplicates(t[valid], v[valid], self.duplicates, name)
            st.duplicates += n_dup
            if tc.size == 0:
                continue
            if st.rate_hz == 0.0 and (tc.size >= 16 or final) and tc.size >= 2:
                if tc is t:  # the group's own times: one median for all its channels valid on every row
                    if "median_dt" not in shared:
                        shared["median_dt"] = float(np.median(np.diff(t)))
                    dt = shared["median_dt"]
                else:
                    dt = float(np.median(np.diff(tc)))
                st.rate_hz = 1e9 / dt if dt > 0 else 0.0
            raw_period = 1e9 / st.rate_hz if st.rate_hz else float(self.gap_ns)
            aa = st.spec.kind == "continuous" and st.rate_hz > 1.25 * self.grid.rate_hz
            margin = 2 * raw_period
            if aa:
                m = math.ceil(st.rate_hz / self.grid.rate_hz)
                margin += (10 * m + 2) * self.grid.step_ns / m
            k_from = self.grid.ceil_index(int(tc[0])) if st.k_done is None else st.k_done
            if st.k_done is None:
                st.before_start += int((tc < self.grid.t0_ns).sum())
            k_to = self.grid.floor_index(int(tc[-1])) + 1 if final else self.grid.floor_index(int(tc[-1] - margin)) + 1
            if k_to > k_from:
                same_times = tc is t  # every row valid, no duplicates: the group's own times
                gap = self._gap(st)
                key = ("all", k_from, k_to, gap) if same_times else (name,)
                plan = plans.get(key)
                if plan is None:
                    plan = TimePlan(tc, self.grid, k_from, k_to, gap)
                    if same_times:
                        plans[key] = plan
                st.put(k_from, plan.values(vc, st.spec.kind, st.rate_hz))
                st.k_done = k_to
            if st.k_done is not None:
                need = int(self.grid.t0_ns + st.k_done * self.grid.step_ns - margin)
                i = max(0, int(np.searchsorted(tc, need)) - 1)
                need = int(tc[i])
            else:
                need = int(tc[0])
            keep_from = need if keep_from is None else min(keep_from, need)
        if final:
            self._ctx_t, self._ctx_rows = np.empty(0, np.int64), None
            return
        start = int(np.searchsorted(t, keep_from)) if keep_from is not None else 0
        self._ctx_t = t[start:]
        self._ctx_rows = {k: a[start:] for k, a in rows.items()}


def assemble(groups: list[GroupAligner]) -> tuple[int, dict[str, np.ndarray], dict[str, dict]]:
    """Finish every group; return ``(n_rows, columns, stats)`` on the shared grid."""
    for g in groups:
        g.process(final=True)
    n = max((st.filled for g in groups for st in g.channels.values()), default=0)
    columns, stats = {}, {}
    for g in groups:
        for name, st in g.channels.items():
            columns[name] = st.finish(n)
            stats[name] = st.stats()
    return n, columns, stats


@dataclass
class Stream:
    """A whole stream at once (tests, MCAP topics): name, int64 ns times, float64 values."""

    name: str
    t_ns: np.ndarray
    values: np.ndarray
    kind: str = "continuous"
    source: str = ""
    unit: str = ""


def align(streams: list[Stream], rate_hz: float, max_gap_s: float, duplicates: str = "keep_last",
          t0_ns: int | None = None):
    """Align whole streams. Returns ``(t0_ns, grid_ns, columns, stats)``."""
    firsts = [int(s.t_ns[~np.isnan(s.values)].min()) for s in streams if np.isfinite(s.values).any()]
    if not firsts:
        raise TimestampError("no samples to align: every mapped channel is empty")
    grid = Grid(min(firsts) if t0_ns is None else t0_ns, rate_hz)
    groups = []
    for s in streams:
        spec = ChannelSpec(s.name, s.kind, s.unit, s.source)
        g = GroupAligner(grid, [spec], lambda rows, n=s.name: {n: rows["v"]}, max_gap_s, duplicates)
        g.push(s.t_ns, {"v": s.values})
        groups.append(g)
    n, columns, stats = assemble(groups)
    return grid.t0_ns, grid.times(0, n), columns, stats
