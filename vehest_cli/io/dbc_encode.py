"""Vectorised DBC encoding (the inverse of :mod:`vehest_cli.io.dbc`), for log writers.

``raw = round((physical - offset) / scale)``, clipped to the field's range, two's
complement for signed fields, packed little- or big-endian at the signal's bit position.
Multiplexed signals are written only in frames whose multiplexer value selects them.
"""

from __future__ import annotations

import numpy as np

from .dbc import MessagePlan, SignalPlan


def _raw(s: SignalPlan, phys: np.ndarray) -> np.ndarray:
    if s.is_float:
        if s.length == 32:
            return phys.astype(np.float32).view(np.uint32).astype(np.uint64)
        return phys.astype(np.float64).view(np.uint64)
    r = np.round((phys - s.offset) / s.scale)
    if s.signed:
        lo, hi = -(1 << (s.length - 1)), (1 << (s.length - 1)) - 1
        r = np.clip(r, lo, hi).astype(np.int64)
        return (r.view(np.uint64) & np.uint64((1 << s.length) - 1))
    return np.clip(r, 0, (1 << s.length) - 1).astype(np.uint64)


def _place(data: np.ndarray, s: SignalPlan, raw: np.ndarray, rows: np.ndarray | None = None) -> None:
    field = raw << np.uint64(s.shift)
    mask = np.uint64(((1 << s.length) - 1) << s.shift) if s.shift + s.length <= 64 else None
    if mask is None or s.nbytes > 8:
        raise ValueError(f"{s.name}: fields spanning 9 bytes are not supported by the encoder")
    target = data if rows is None else data[rows]
    for j in range(s.nbytes):
        k = (s.nbytes - 1 - j) if s.big_endian else j
        byte = ((field >> np.uint64(8 * k)) & np.uint64(0xFF)).astype(np.uint8)
        bmask = np.uint8((int(mask) >> (8 * k)) & 0xFF)
        col = s.byte0 + j
        target[:, col] = (target[:, col] & ~bmask) | (byte & bmask)
    if rows is not None:
        data[rows] = target


def encode(plan: MessagePlan, values: dict[str, np.ndarray], n: int) -> np.ndarray:
    """Payloads (n, plan.length) uint8 for physical ``values`` by signal name (missing: 0)."""
    data = np.zeros((n, plan.length), np.uint8)
    by_name = {s.name: s for s in plan.signals}
    for s in plan.signals:
        if s.name not in values:
            continue
        raw = _raw(s, np.broadcast_to(np.asarray(values[s.name], np.float64), (n,)))
        if s.mux_signal is None:
            _place(data, s, raw)
        else:
            mux_vals = np.broadcast_to(np.asarray(values[s.mux_signal]), (n,))
            rows = np.flatnonzero(np.isin(mux_vals, s.mux_ids))
            if rows.size:
                _place(data, s, raw[rows], rows)
    _ = by_name
    return data
