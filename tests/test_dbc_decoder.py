"""Vectorised DBC decoding against cantools' ``decode_message``, the reference."""

from __future__ import annotations

import math

import cantools
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from vehest_cli.io.dbc import DbcDecoder, MessagePlan, load_databases, pgn_of
from vehest_cli.io.frames import FrameBatch

from .conftest import DEMO_DBC, realdata

FD_LENGTHS = [8, 12, 16, 20, 24, 32, 48, 64]


def _bits(start: int, length: int, big_endian: bool) -> set[int]:
    """Physical bit positions (byte*8 + bit) a DBC signal occupies."""
    if not big_endian:
        return set(range(start, start + length))
    m0 = 8 * (start // 8) + (7 - start % 8)
    out = set()
    for m in range(m0, m0 + length):
        out.add(8 * (m // 8) + (7 - m % 8))
    return out


@st.composite
def dbc_message(draw):
    """A random DBC message: byte orders, signedness, floats, scale/offset, multiplexing."""
    length = draw(st.sampled_from(FD_LENGTHS[:3] + [64]))
    extended = draw(st.booleans())
    frame_id = draw(st.integers(0x800, 0x1FFFFFFF)) if extended else draw(st.integers(0, 0x7FF))
    used: set[int] = set()
    lines = []
    muxed = draw(st.booleans())
    if muxed:
        used |= set(range(0, 8))
        lines.append(' SG_ Mux M : 0|8@1+ (1,0) [0|255] "" X')
    n_signals = draw(st.integers(1, 8))
    floats = {}
    for k in range(n_signals):
        kind = draw(st.sampled_from(["int", "int", "int", "float32", "float64"]))
        if kind == "float32":
            bits_len = 32
        elif kind == "float64":
            bits_len = 64
        else:
            bits_len = draw(st.integers(1, 64))
        big = draw(st.booleans())
        start = draw(st.integers(0, length * 8 - 1))
        occupied = _bits(start, bits_len, big)
        if max(occupied) >= length * 8 or min(occupied) < 0 or occupied & used:
            continue
        if big:  # Motorola: the run must stay inside the frame in network order
            m0 = 8 * (start // 8) + (7 - start % 8)
            if m0 + bits_len > length * 8:
                continue
        used |= occupied
        signed = draw(st.booleans()) if kind == "int" else False
        scale = draw(st.sampled_from([1, 0.5, 0.01, 0.125, 3, 1e-3, 0.0625]))
        offset = draw(st.sampled_from([0, -40, 100, -0.5, 1000]))
        mux = ""
        if muxed and draw(st.booleans()):
            mux = f" m{draw(st.integers(0, 3))}"
        name = f"S{k}"
        lines.append(f' SG_ {name}{mux} : {start}|{bits_len}@{0 if big else 1}{"-" if signed else "+"} '
                     f'({scale},{offset}) [0|0] "" X')
        if kind != "int":
            floats[name] = 1 if kind == "float32" else 2
    if len(lines) == (1 if muxed else 0):
        lines.append(' SG_ Only : 0|8@1+ (1,0) [0|255] "" X' if not muxed else ' SG_ Only : 8|8@1+ (1,0) [0|255] "" X')
    dbc_id = frame_id | (0x80000000 if extended else 0)
    text = ['VERSION ""', "", "NS_ :", "", "BS_:", "", "BU_: X", "", f"BO_ {dbc_id} M1: {length} X", *lines, ""]
    for name, code in floats.items():
        text.append(f"SIG_VALTYPE_ {dbc_id} {name} : {code};")
    return "\n".join(text) + "\n"


def _compare(msg, plan_values, payloads, lengths):
    compared = 0
    for i in range(len(payloads)):
        try:
            ref = msg.decode(bytes(payloads[i][: lengths[i]]), decode_choices=False, scaling=True,
                             allow_truncated=True, allow_excess=True)
        except cantools.database.errors.DecodeError as exc:
            # cantools refuses a multiplexer value no page defines (vehest leaves those pages
            # NaN) and some truncated multiplexed frames (vehest decodes what fits)
            if "multiplexer id" in str(exc) and lengths[i] == msg.length:
                for s in msg.signals:
                    if s.multiplexer_ids:
                        assert math.isnan(plan_values[s.name][i])
            continue
        compared += 1
        for s in msg.signals:
            v = plan_values[s.name][i]
            if s.name in ref:
                r = float(ref[s.name])
                if math.isnan(r):
                    assert math.isnan(v), (s.name, i)
                else:
                    assert v == pytest.approx(r, rel=1e-12, abs=1e-12), (s.name, i, payloads[i].tobytes().hex())
            else:
                assert math.isnan(v), (s.name, i, "cantools decodes nothing here, vehest must give NaN")
    return compared


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(text=dbc_message(), seed=st.integers(0, 2**32 - 1), data=st.data())
def test_random_layouts_match_cantools(text, seed, data):
    db = cantools.database.load_string(text, "dbc", strict=False)
    msg = db.messages[0]
    rng = np.random.default_rng(seed)
    n = 24
    payloads = rng.integers(0, 256, (n, msg.length), dtype=np.uint8)
    if any(s.is_multiplexer for s in msg.signals):
        payloads[:, 0] = rng.integers(0, 5, n)  # hit the pages that exist, and one that does not
    lengths = np.full(n, msg.length)
    lengths[: n // 4] = rng.integers(0, msg.length + 1, n // 4)  # short frames, common in real logs
    plan = MessagePlan.from_cantools(msg)
    values, _ = plan.decode(payloads, lengths)
    _compare(msg, values, payloads, lengths)


def test_opendbc_files_match_cantools():
    """Every message of a spread of production DBCs, random payloads, some truncated."""
    folder = realdata("opendbc", "opendbc", "dbc")
    rng = np.random.default_rng(0)
    files = sorted(folder.glob("*.dbc"))
    checked = 0
    for f in files:
        try:
            db = cantools.database.load_file(str(f), strict=False)
        except Exception:
            continue  # the 21 files cantools refuses are listed in DBC_LOAD_REPORT_cantools45.txt
        for msg in db.messages:
            n = 6
            payloads = rng.integers(0, 256, (n, max(msg.length, 1)), dtype=np.uint8)
            lengths = np.full(n, msg.length)
            lengths[0] = rng.integers(0, msg.length + 1)
            values, _ = MessagePlan.from_cantools(msg).decode(payloads, lengths)
            _compare(msg, values, payloads, lengths)
            checked += 1
    assert checked > 1000


def _demo_batch(frames) -> FrameBatch:
    n = len(frames.data)
    data = np.zeros((n, 64), np.uint8)
    for i, d in enumerate(frames.data):
        data[i, : len(d)] = np.frombuffer(d, np.uint8)
    return FrameBatch(frames.t_ns, frames.can_id, frames.extended, np.ones(n, np.uint16),
                      np.array([len(d) for d in frames.data], np.uint8), frames.fd, data)


def test_streaming_decoder_matches_cantools_on_demo_bus(demo_frames):
    db = cantools.database.load_file(str(DEMO_DBC))
    dec = DbcDecoder([db], keep=True)
    batch = _demo_batch(demo_frames)
    half = len(batch) // 2
    dec.feed(batch.take(np.arange(half)))  # two batches: results must concatenate in order
    dec.feed(batch.take(np.arange(half, len(batch))))
    res = dec.result()
    assert dec.frames_decoded == len(batch)
    for (name, bus), d in res.items():
        msg = db.get_message_by_name(name)
        rows = [i for i in range(len(batch)) if demo_frames.can_id[i] == msg.frame_id]
        assert np.array_equal(d.t_ns, demo_frames.t_ns[rows])
        for j, i in enumerate(rows[:200]):
            ref = msg.decode(demo_frames.data[i], decode_choices=False)
            for sig in msg.signals:
                if sig.name in ref:
                    assert d.values[sig.name][j] == pytest.approx(float(ref[sig.name]), rel=1e-12, abs=1e-12)
                else:
                    assert math.isnan(d.values[sig.name][j])


def test_j1939_matching_ignores_priority_and_source_address():
    db = cantools.database.load_file(str(DEMO_DBC))
    msg = db.get_message_by_name("ENGINE_EEC1")  # 0x0CF004FE: PGN 0xF004 (PDU2)
    payload = msg.encode({"EngTorqueMode": 1, "DriverDemandPct": 10, "EngTorque": 250.0, "EngSpeed": 1500.0,
                          "EngSourceAddr": 0})
    ids = np.array([0x0CF004FE, 0x18F00400, 0x0CF00417], np.uint32)  # other priority, other source address
    data = np.zeros((3, 8), np.uint8)
    data[:] = np.frombuffer(payload, np.uint8)
    batch = FrameBatch(np.arange(3, dtype=np.int64), ids, np.ones(3, bool), np.ones(3, np.uint16),
                       np.full(3, 8, np.uint8), np.zeros(3, bool), data)
    plain = DbcDecoder([db])
    plain.feed(batch)
    assert plain.frames_decoded == 1
    j = DbcDecoder([db], j1939=True, keep=True)
    j.feed(batch)
    assert j.frames_decoded == 3
    d = j.result()[("ENGINE_EEC1", 1)]
    assert np.allclose(d.values["EngTorque"], 250.0)
    assert np.allclose(d.values["EngSpeed"], 1500.0)


def test_pgn_of_pdu1_drops_destination():
    # PF = 0xEA (< 240, PDU1): destination byte is not part of the PGN
    assert int(pgn_of(0x18EA00FE)) == 0xEA00
    assert int(pgn_of(0x18EA17FE)) == 0xEA00
    assert int(pgn_of(0x18FEF100)) == 0xFEF1


def test_short_frames_leave_missing_signals_nan_and_are_counted():
    db = cantools.database.load_file(str(DEMO_DBC))
    msg = db.get_message_by_name("WHEEL_SPEEDS")
    full = msg.encode({"WhlSpd_FL": 10.0, "WhlSpd_FR": 20.0, "WhlSpd_RL": 30.0, "WhlSpd_RR": 40.0})
    data = np.zeros((2, 8), np.uint8)
    data[:] = np.frombuffer(full, np.uint8)
    batch = FrameBatch(np.arange(2, dtype=np.int64), np.full(2, msg.frame_id, np.uint32), np.zeros(2, bool),
                       np.ones(2, np.uint16), np.array([8, 4], np.uint8), np.zeros(2, bool), data)
    dec = DbcDecoder([db], keep=True)
    dec.feed(batch)
    v = dec.result()[("WHEEL_SPEEDS", 1)].values
    assert v["WhlSpd_FL"][1] == pytest.approx(10.0) and v["WhlSpd_FR"][1] == pytest.approx(20.0)
    assert math.isnan(v["WhlSpd_RL"][1]) and math.isnan(v["WhlSpd_RR"][1])
    assert dec.short_frames == {"WHEEL_SPEEDS": 1}


def test_unloadable_dbc_is_a_config_error(tmp_path):
    from vehest_cli.errors import ConfigError

    bad = tmp_path / "bad.dbc"
    bad.write_text("BO_ this is not a dbc\n")
    with pytest.raises(ConfigError, match="bad.dbc"):
        load_databases([bad])


def test_a_double_signal_that_overflows_its_scale_is_inf_without_a_numpy_warning():
    """A 64-bit IEEE signal whose value times the DBC's scale exceeds a double: inf, as cantools
    decodes it, and no RuntimeWarning printed among the tool's own warnings."""
    import struct
    import warnings

    text = ('VERSION ""\nBU_: ECU\nBO_ 100 BIG: 8 ECU\n SG_ V : 0|64@1- (1e10,0) [0|0] "" ECU\n'
            'SIG_VALTYPE_ 100 V : 2;\n')
    msg = cantools.database.load_string(text, "dbc").messages[0]
    payload = struct.pack("<d", 1e300)
    ref = msg.decode(payload, decode_choices=False)["V"]
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        values, _ = MessagePlan.from_cantools(msg).decode(np.frombuffer(payload, np.uint8)[None, :], np.array([8]))
    assert math.isinf(ref) and values["V"][0] == ref
