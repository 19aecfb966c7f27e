"""Physical signals to CAN frames as a logger records them.

Each DBC message is sent at its cycle time (``GenMsgCycleTime``) with a random phase and
timing jitter (a fraction of the period), optionally delayed (CAN and ECU latency); its
signals are sampled at the send times from uniformly sampled physical signals, encoded by
the DBC (quantization and range clipping happen there), and every message gets its rolling
``*Counter`` signal.  The result is time-ordered frames ready for any writer.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np


@dataclass
class Frames:
    t_ns: np.ndarray  # since the trip start
    can_id: np.ndarray
    extended: np.ndarray
    fd: np.ndarray
    data: list[bytes]
    truth: dict


def bus_frames(db, fs_hz: float, physical: dict[str, dict[str, np.ndarray]], duration_s: float, rng,
               jitter: float = 0.05, delays_s: dict[str, tuple[float, float]] | None = None,
               extra: Callable[[str, np.ndarray], dict] | None = None, truth: dict | None = None) -> Frames:
    """Frames of every message of ``db`` that ``physical`` (or ``extra``) provides.

    ``physical[message][signal]``: values sampled at ``fs_hz`` from t = 0.  ``delays_s``:
    per message (mean, sd) latency.  ``extra(message, send_times)``: signals computed at the
    send times themselves (multiplexed pages, say).
    """
    from ..io.dbc import MessagePlan
    from ..io.dbc_encode import encode

    delays_s = delays_s or {}
    all_t, all_id, all_ext, all_fd, all_data = [], [], [], [], []
    for msg in db.messages:
        if msg.name not in physical and extra is None:
            continue
        period = (msg.cycle_time or 100) / 1000.0
        k = np.arange(int(duration_s / period))
        tm = k * period + rng.uniform(0, jitter * period, k.size) + rng.uniform(0, period)
        tm = tm[tm < duration_s]
        mean, sd = delays_s.get(msg.name, (0.0, 0.0))
        sample_t = tm - np.clip(rng.normal(mean, sd, tm.size), 0.0, None) if mean or sd else tm
        n = next(iter(physical[msg.name].values())).size if physical.get(msg.name) else 0
        idx = np.clip(np.round(sample_t * fs_hz).astype(int), 0, max(n - 1, 0))
        vals = {name: arr[idx] for name, arr in physical.get(msg.name, {}).items()}
        if extra is not None:
            more = extra(msg.name, tm)
            if more is None and not vals:
                continue
            vals.update(more or {})
        if not vals:
            continue
        for sig in msg.signals:
            if sig.name.endswith("Counter") and sig.name not in vals:
                vals[sig.name] = np.arange(tm.size) % (1 << sig.length)
        payload = encode(MessagePlan.from_cantools(msg), vals, tm.size)
        all_t.append(np.round(tm * 1e9).astype(np.int64))
        all_id.append(np.full(tm.size, msg.frame_id, np.uint32))
        all_ext.append(np.full(tm.size, msg.is_extended_frame))
        all_fd.append(np.full(tm.size, msg.length > 8))
        all_data.extend(bytes(r) for r in payload)
    t_ns = np.concatenate(all_t)
    order = np.argsort(t_ns, kind="stable")
    return Frames(t_ns[order], np.concatenate(all_id)[order], np.concatenate(all_ext)[order],
                  np.concatenate(all_fd)[order], [all_data[i] for i in order], truth or {})
