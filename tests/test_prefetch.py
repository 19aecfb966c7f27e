"""The reader thread's hand-off (io/prefetch.py): order, errors, and the in-flight bounds."""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest

from vehest_cli.io.frames import FrameBatch
from vehest_cli.io.prefetch import nbytes_of, prefetch


def _batch(n: int, value: int = 0) -> FrameBatch:
    b = FrameBatch.empty()
    b.t_ns = np.full(n, value, np.int64)
    return b


def test_items_arrive_in_order_and_all_of_them():
    assert list(prefetch(iter(range(1000)), depth=3)) == list(range(1000))


def test_a_reader_error_reaches_the_consumer_after_the_items_before_it():
    def items():
        yield 1
        yield 2
        raise ValueError("damaged at byte 42")

    got = []
    with pytest.raises(ValueError, match="byte 42"):
        for x in prefetch(items()):
            got.append(x)
    assert got == [1, 2]


def test_nbytes_counts_a_batch_s_arrays():
    b = _batch(1000)
    assert nbytes_of(b) == 1000 * 8 == b.t_ns.nbytes
    assert nbytes_of(7) == 0


@pytest.mark.parametrize("depth,max_bytes", [(16, 3 * 8000), (2, 10**9)])
def test_in_flight_never_exceeds_the_count_or_the_byte_budget(depth, max_bytes):
    """The producer counts what it has made; the consumer, slow, what it has taken.  The
    difference (in flight: in the queue or waiting to be put) is bounded by both limits
    (plus the one item the producer holds while it waits)."""
    made, taken, worst = [0], [0], [0]
    lock = threading.Lock()

    def items():
        for k in range(60):
            with lock:
                made[0] += 1
                worst[0] = max(worst[0], made[0] - taken[0])
            yield _batch(1000, k)

    out = []
    for b in prefetch(items(), depth=depth, max_bytes=max_bytes):
        time.sleep(0.002)
        out.append(int(b.t_ns[0]))
        with lock:
            taken[0] += 1
    assert out == list(range(60))
    limit = min(depth, max_bytes // 8000) + 2  # + the item being made, + the one held before the put
    assert worst[0] <= limit


def test_an_item_larger_than_the_budget_still_passes_alone():
    out = list(prefetch(iter([_batch(10), _batch(100_000), _batch(10)]), max_bytes=1000))
    assert [len(b) for b in out] == [10, 100_000, 10]


def test_a_consumer_that_stops_early_stops_the_reader():
    seen = []

    def items():
        for k in range(10**6):
            seen.append(k)
            yield k

    for x in prefetch(items(), depth=4):
        if x == 10:
            break
    time.sleep(0.3)
    n = len(seen)
    time.sleep(0.3)
    assert len(seen) == n < 100
