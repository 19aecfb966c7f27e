"""Wild timestamps (issue 13): an isolated frame far in the future or past, a run of them,
and a clock jump, against the time guard and through ingest (the grid is never sized by one
frame)."""

from __future__ import annotations

import numpy as np

from vehest_cli.io.timeguard import TimeGuard

S = 10**9


def _run(guard, t, chunk=1000):
    kept, held = [], np.empty(0, np.int64)
    for a in range(0, t.size, chunk):
        batch = np.r_[held, t[a:a + chunk]]
        final = a + chunk >= t.size
        keep, hold = guard.keep(batch, final=final)
        decided = batch[: batch.size - hold]
        kept.append(decided[keep[: decided.size]])
        held = batch[batch.size - hold:]
    return np.concatenate(kept)


def test_a_clean_log_keeps_everything():
    t = np.arange(100_000, dtype=np.int64) * 10**7  # 100 Hz, 1000 s
    assert np.array_equal(_run(TimeGuard(), t), t)


def test_one_frame_78_hours_late_is_left_out_and_counted():
    t = np.arange(50_000, dtype=np.int64) * 10**7
    bad = t.copy()
    bad[30_000] += 78 * 3600 * S
    g = TimeGuard()
    kept = _run(g, bad)
    assert kept.size == t.size - 1 and kept.max() <= t.max()
    assert g.outliers == 1 and g.jump is None and "1 frames" in g.warnings("x.blf")[0]


def test_a_run_of_wild_frames_and_one_at_a_batch_boundary():
    t = np.arange(20_000, dtype=np.int64) * 10**7
    bad = t.copy()
    bad[5000:5040] -= 10**9 * S  # 40 frames decades early
    bad[999] += 10**6 * S  # the last frame of the first batch
    g = TimeGuard()
    kept = _run(g, bad)
    assert kept.size == t.size - 41 and g.outliers == 41


def test_a_clock_jump_keeps_the_part_before_and_says_where():
    t = np.arange(30_000, dtype=np.int64) * 10**7
    bad = t.copy()
    bad[12_000:] += 5 * 3600 * S  # the clock jumps 5 h forward and stays
    g = TimeGuard()
    kept = _run(g, bad)
    assert kept.size == 12_000 and g.jump is not None and g.after_jump == 18_000
    assert "+5.00 h after frame 12000" in g.warnings("x.blf")[-1]


def test_ingest_of_a_blf_with_one_wild_frame_stays_small(tmp_path):
    import can

    from vehest_cli.config import load_config
    from vehest_cli.io.ingest import ingest_log
    from vehest_cli.sim.demo_bus import demo_frames
    from vehest_cli.sim.writers import to_messages

    from .conftest import DEFAULT_CONFIG

    msgs = list(to_messages(demo_frames(duration_s=20.0, seed=3)))
    msgs[len(msgs) // 2].timestamp += 78 * 3600
    p = tmp_path / "wild.blf"
    with can.BLFWriter(str(p)) as w:
        for m in msgs:
            w.on_message_received(m)
    trip = ingest_log(p, load_config(DEFAULT_CONFIG))
    assert trip.meta["duration_s"] < 25 and len(trip) < 2600
    assert any("far outside" in w for w in trip.meta["warnings"])
