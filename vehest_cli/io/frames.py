"""Columnar CAN frame batches: what every CAN reader yields, never one object per frame."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class FrameBatch:
    """A batch of CAN / CAN FD data frames in arrival order.

    Attributes
    ----------
    t_ns : int64 [ns]  absolute time since the Unix epoch (or since the log start when the
        log has no absolute start time); int64 keeps nanoseconds on logs of any length.
    can_id : uint32    arbitration id without the extended-id flag.
    extended : bool    29-bit id.
    bus : uint16       bus channel, 1-based as CANoe/CANalyzer show it (CAN 1, CAN 2, ...).
    length : uint8     number of valid data bytes.
    fd : bool          CAN FD frame.
    data : uint8 (n, width)  payload, zero-padded to the batch width (8, or 64 with CAN FD).
    """

    t_ns: np.ndarray
    can_id: np.ndarray
    extended: np.ndarray
    bus: np.ndarray
    length: np.ndarray
    fd: np.ndarray
    data: np.ndarray

    def __len__(self) -> int:
        return int(self.t_ns.shape[0])

    @classmethod
    def empty(cls, width: int = 8) -> "FrameBatch":
        return cls(
            t_ns=np.empty(0, np.int64), can_id=np.empty(0, np.uint32), extended=np.empty(0, bool),
            bus=np.empty(0, np.uint16), length=np.empty(0, np.uint8), fd=np.empty(0, bool),
            data=np.empty((0, width), np.uint8),
        )

    def take(self, index: np.ndarray) -> "FrameBatch":
        return FrameBatch(self.t_ns[index], self.can_id[index], self.extended[index], self.bus[index],
                          self.length[index], self.fd[index], self.data[index])

    @staticmethod
    def concat(batches: list["FrameBatch"]) -> "FrameBatch":
        batches = [b for b in batches if len(b)]
        if not batches:
            return FrameBatch.empty()
        width = max(b.data.shape[1] for b in batches)
        data = np.zeros((sum(len(b) for b in batches), width), np.uint8)
        row = 0
        for b in batches:
            data[row:row + len(b), : b.data.shape[1]] = b.data
            row += len(b)
        return FrameBatch(
            np.concatenate([b.t_ns for b in batches]), np.concatenate([b.can_id for b in batches]),
            np.concatenate([b.extended for b in batches]), np.concatenate([b.bus for b in batches]),
            np.concatenate([b.length for b in batches]), np.concatenate([b.fd for b in batches]), data,
        )


@dataclass
class TopicData:
    """One source of sampled values: an MCAP topic, or a group of an MF4 file's decoded
    channels (``schema == "mdf"``; topic ``mdf/<group>``, fields its channel names).
    ``units``: a field's unit as the file declares it (MF4), when it has one."""

    topic: str
    schema: str
    encoding: str
    t_ns: np.ndarray
    fields: dict[str, np.ndarray]
    count: int
    units: dict[str, str] = field(default_factory=dict)


@dataclass
class ReadReport:
    """What a reader saw besides the data frames it yielded."""

    path: str = ""
    format: str = ""
    start_ns: int | None = None  # absolute start from the file header, when it has one
    data_frames: int = 0
    error_frames: int = 0
    remote_frames: int = 0
    other_objects: int = 0
    warnings: list[str] = field(default_factory=list)
    truncated: bool = False

    def as_dict(self) -> dict:
        return {
            "format": self.format, "data_frames": self.data_frames, "error_frames": self.error_frames,
            "remote_frames": self.remote_frames, "other_objects": self.other_objects,
            "truncated": self.truncated, "warnings": list(self.warnings),
        }
