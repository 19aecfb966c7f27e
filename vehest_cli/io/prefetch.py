"""Run a batch iterator in a background thread, so reading overlaps decoding and aligning.

zlib inflation and most numpy work release the GIL, so on two cores the reader's work
(inflate, object scan, field gathers) runs beside the decoder's and aligner's.  At most
``depth`` batches and ``max_bytes`` of their arrays are in flight (memory stays bounded; one
batch larger than the budget still passes, alone).  The budget must cover the consumer's
longest pause: the aligner turns a group's buffered rows into grid values in one go (60-100 ms
for five anti-aliased 500 Hz channels at 262,144 rows), and a reader held back during it idles.
With 4 batches in flight the main thread then waited 0.9 s for the reader on a 5 M-frame BLF;
with 16, 0.3-0.45 s (`benchmarks/bench_ingest.py`, docs/benchmarks.md).  An exception in the
reader is re-raised in the consumer, at the point where the data stops.
"""

from __future__ import annotations

import queue
import threading
from collections.abc import Iterable, Iterator
from typing import TypeVar

T = TypeVar("T")
_DONE = object()
DEPTH = 16
MAX_BYTES = 64 * 1024 * 1024


def nbytes_of(item: object) -> int:
    """Bytes of the numpy arrays an item holds as attributes (a FrameBatch's columns)."""
    fields = getattr(item, "__dict__", None)
    if not fields:
        return 0
    return sum(int(getattr(v, "nbytes", 0) or 0) for v in fields.values())


def prefetch(items: Iterable[T], depth: int = DEPTH, max_bytes: int = MAX_BYTES) -> Iterator[T]:
    q: queue.Queue = queue.Queue(maxsize=depth)
    stop = threading.Event()
    budget = threading.Condition()
    in_flight = [0]  # bytes produced and not yet taken by the consumer

    def produce() -> None:
        try:
            for item in items:
                size = nbytes_of(item)
                with budget:  # wait for room, unless nothing is in flight (a big batch passes alone)
                    while in_flight[0] and in_flight[0] + size > max_bytes and not stop.is_set():
                        budget.wait(timeout=0.1)
                    in_flight[0] += size
                while not stop.is_set():
                    try:
                        q.put((item, size), timeout=0.1)
                        break
                    except queue.Full:
                        continue
                if stop.is_set():
                    return
            q.put((_DONE, 0))
        except BaseException as exc:  # handed to the consumer
            q.put((exc, 0))

    worker = threading.Thread(target=produce, name="vehest-reader", daemon=True)
    worker.start()
    try:
        while True:
            item, size = q.get()
            if size:
                with budget:
                    in_flight[0] -= size
                    budget.notify()
            if item is _DONE:
                return
            if isinstance(item, BaseException):
                raise item
            yield item
    finally:
        stop.set()
        with budget:
            budget.notify()
        worker.join(timeout=5)
