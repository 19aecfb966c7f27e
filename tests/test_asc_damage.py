"""ASC damage that crashed or went unwarned (issue 13), each reproduced before the fix: a cut
last line is dropped and named, a file without its end marker is called truncated, and lines
no CAN frame can be (100 data bytes, a channel beyond 16 bits, an id beyond 29 bits) are
skipped with a warning naming them while every other frame is kept."""

from __future__ import annotations

import pytest

from vehest_cli.io.asc import AscReader
from vehest_cli.io.frames import FrameBatch


@pytest.fixture(scope="module")
def asc_text(tmp_path_factory):
    from vehest_cli.sim.demo_bus import demo_frames
    from vehest_cli.sim.writers import write_asc

    p = tmp_path_factory.mktemp("asc") / "d.asc"
    write_asc(demo_frames(duration_s=1.0, seed=1), p)
    return p.read_text()


def _read(tmp_path, text, name="x.asc"):
    p = tmp_path / name
    p.write_text(text)
    r = AscReader(p)
    return FrameBatch.concat(list(r)), r.report


def _python_can_frames(tmp_path, text):
    import can

    p = tmp_path / "ref.asc"
    p.write_text(text)
    return [m for m in can.ASCReader(str(p)) if not (m.is_error_frame or m.is_remote_frame)]


def test_the_intact_file_has_no_warning(tmp_path, asc_text):
    got, rep = _read(tmp_path, asc_text)
    assert len(got) == len(_python_can_frames(tmp_path, asc_text)) and not rep.truncated and not rep.warnings


def test_a_last_line_cut_inside_its_data_is_dropped_and_named(tmp_path, asc_text):
    lines = asc_text.splitlines(keepends=True)
    k = len(lines) // 2
    cut = "".join(lines[:k]) + lines[k][: len(lines[k]) // 2]  # mid-line, no end of line
    got, rep = _read(tmp_path, cut)
    complete = _python_can_frames(tmp_path, "".join(lines[:k]))
    assert len(got) == len(complete)
    assert [bytes(d[:n]) for d, n in zip(got.data, got.length)] == [bytes(m.data) for m in complete]
    assert rep.truncated and any(f"line {k + 1}" in w and "cut" in w for w in rep.warnings)


def test_a_file_without_its_end_marker_is_truncated(tmp_path, asc_text):
    lines = asc_text.splitlines(keepends=True)
    got, rep = _read(tmp_path, "".join(lines[: len(lines) // 3]))
    assert len(got) > 0 and rep.truncated and any("End TriggerBlock" in w for w in rep.warnings)


@pytest.mark.parametrize("bad", [
    " 0.500000 CANFD   1 Rx        200      1 0 f 100 " + " ".join(["11"] * 100) + "  0 0 3000 0 0 0 0 0\n",
    " 0.500000 70000  310             Rx   d 8 2F 00 00 00 00 00 41 03\n",
    " 0.500000 1  1FFFFFFFFFx             Rx   d 8 2F 00 00 00 00 00 41 03\n",
])
def test_lines_no_can_frame_can_be_are_skipped_with_a_warning(tmp_path, asc_text, bad):
    lines = asc_text.splitlines(keepends=True)
    k = len(lines) // 2
    got, rep = _read(tmp_path, "".join(lines[:k] + [bad] + lines[k:]))
    ref, _ = _read(tmp_path, asc_text, "ref2.asc")
    assert len(got) == len(ref)
    assert any(f"line {k + 1}" in w for w in rep.warnings)


def test_a_gzipped_asc_with_one_huge_line_stays_small(tmp_path, asc_text):
    import gzip
    import tracemalloc

    lines = asc_text.splitlines(keepends=True)
    k = len(lines) // 2
    p = tmp_path / "huge.asc.gz"
    with gzip.open(p, "wt") as f:
        f.write("".join(lines[:k]))
        for _ in range(64):  # a 64 MB line
            f.write("A" * (1 << 20))
        f.write("\n" + "".join(lines[k:]))
    tracemalloc.start()
    r = AscReader(p)
    got = FrameBatch.concat(list(r))
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    ref, _ = _read(tmp_path, asc_text, "ref3.asc")
    assert len(got) == len(ref) and peak < 32 << 20
    assert any("longer than" in w for w in r.report.warnings)


def test_a_quarter_gigabyte_of_blank_lines_is_skipped_and_counted(tmp_path, asc_text):
    """256 MiB of newlines, gzip'd to about 1 MB (the issue's 1 GiB hung for over ten minutes,
    one Python step per line): skipped in bulk, with the line numbers after them still right,
    under an alarm.  (``benchmarks/bench_damage_memory.py`` ingests 512 MiB of them.)"""
    import gzip
    import signal

    lines = asc_text.splitlines(keepends=True)
    k = len(lines) // 2
    blank = 256 << 20
    bad = " 0.500000 70000  310             Rx   d 8 2F 00 00 00 00 00 41 03\n"
    p = tmp_path / "blank.asc.gz"
    with gzip.open(p, "wb", compresslevel=1) as f:
        f.write("".join(lines[:k]).encode())
        piece = b"\n" * (64 << 20)
        for _ in range(blank // len(piece)):
            f.write(piece)
        f.write(("  \t\r\n" + bad + "".join(lines[k:])).encode())

    def alarm(*_):
        raise TimeoutError("over 60 s")

    old = signal.signal(signal.SIGALRM, alarm)
    signal.alarm(60)
    try:
        r = AscReader(p)
        got = FrameBatch.concat(list(r))
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old)
    ref, _ = _read(tmp_path, asc_text, "ref4.asc")
    assert len(got) == len(ref)
    assert any(f"line {k + blank + 2}" in w for w in r.report.warnings), r.report.warnings
