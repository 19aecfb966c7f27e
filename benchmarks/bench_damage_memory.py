"""Peak memory of ``vehest ingest`` on damaged logs: the memory rule of issue 13.

The rule: peak RSS of the ``vehest ingest`` process is at most the output table plus 300 MB,
on any input, damaged or not.  Each mutant is ingested by a whole process (``os.wait4`` gives
its own maximum RSS); the output table is the Arrow size of the parquet written (0 when the
file was refused).  The baseline in the same run is the undamaged log of each format.

Mutants per format (BLF, ASC, ASC.gz, MCAP JSON, MCAP ROS 2), seeded (``--seed``): cuts at
random offsets, byte flips, hostile length/size fields, wild timestamps, and one bomb each:

* BLF: four containers that claim and inflate to 64 MiB each (a few hundred KB of file);
* ASC.gz: 512 MiB of newlines and then one 256 MiB line, gzip'd to under 1 MB;
* MCAP: a zstd chunk declaring 2 GiB of content (about 64 KB of file).

The 5 M-frame figure of the rule is measured by ``bench_ingest.py``.

    python benchmarks/bench_damage_memory.py [--per-kind 6] [--seed 0] [--seconds 60]
"""

from __future__ import annotations

import argparse
import gzip
import io
import os
import struct
import sys
import tempfile
import zlib
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from rss import measure_process  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
CONFIG = REPO / "configs" / "default.yaml"
RULE_MB = 300.0
HOSTILE = [0, 1, 15, 16, 31, 0x7FFFFFFF, 0xFFFFFFFF, 0xFFFFFFFFFFFFFFFF, 64 << 20, 1 << 40]


def run_one(path: Path, out: Path) -> dict:
    """Exit code, wall time, peak RSS [MB] and output table [MB] of one ``vehest ingest`` process."""
    if out.exists():
        out.unlink()
    r = measure_process([sys.executable, "-m", "vehest_cli", "ingest", str(path), "-c", str(CONFIG), "-o", str(out)],
                        timeout_s=600)
    r["table_mb"] = 0.0
    if out.exists():
        import pyarrow.parquet as pq

        r["table_mb"] = pq.read_table(out).nbytes / 2**20
    return r


# ---- the undamaged logs -------------------------------------------------------------------

def base_logs(d: Path, seconds: float) -> dict[str, Path]:
    from vehest_cli.sim.demo_bus import demo_frames
    from vehest_cli.sim.writers import write_asc, write_blf, write_mcap, write_mcap_ros2

    frames = demo_frames(duration_s=seconds, seed=7)
    out = {"blf": d / "base.blf", "asc": d / "base.asc", "asc_gz": d / "base.asc.gz", "mcap_json": d / "base_json.mcap",
           "mcap_ros2": d / "base_ros2.mcap"}
    write_blf(frames, out["blf"])
    write_asc(frames, out["asc"])
    out["asc_gz"].write_bytes(gzip.compress(out["asc"].read_bytes(), 6))
    write_mcap(frames, out["mcap_json"])
    write_mcap_ros2(frames, out["mcap_ros2"])
    return out


# ---- mutations (independent of the test suite's campaign) ---------------------------------

def cut(blob: bytes, rng) -> bytes:
    return blob[: int(rng.uniform(0.02, 0.98) * len(blob))]


def flip(blob: bytes, rng) -> bytes:
    b = bytearray(blob)
    start = int(rng.integers(0, len(b) - 1))
    for k in range(start, min(start + int(rng.integers(1, 33)), len(b))):
        b[k] ^= int(rng.integers(1, 256))
    return bytes(b)


def hostile_field(blob: bytes, rng, kind: str) -> bytes:
    b = bytearray(blob)
    pos = int(rng.integers(16, len(b) - 16))
    if kind == "blf":
        sig = b.find(b"LOBJ", pos)
        pos = sig + 8 if sig >= 0 else pos
    wide = bool(rng.integers(0, 2))
    fmt = "<Q" if wide else "<I"
    value = HOSTILE[int(rng.integers(0, len(HOSTILE)))] & ((1 << (8 * struct.calcsize(fmt))) - 1)
    struct.pack_into(fmt, b, pos, value)
    return bytes(b)


def wild_time_can(path: Path, rng, dest: Path) -> None:
    """Re-write a CAN log through python-can with a few timestamps thrown hours or years away."""
    import can

    reader = can.BLFReader if path.suffix == ".blf" else can.ASCReader
    writer = can.BLFWriter if dest.suffix == ".blf" else can.ASCWriter
    msgs = list(reader(str(path)))
    for _ in range(3):
        msgs[int(rng.integers(0, len(msgs)))].timestamp += float(rng.choice([78 * 3600.0, 1e9, -5e8, 3e7]))
    with writer(str(dest)) as w:
        for m in msgs:
            w.on_message_received(m)


def wild_time_mcap(blob: bytes, rng) -> bytes:
    """A few message records' log_time moved by hours or years (chunks are uncompressed in our
    writers' output only when they are small; otherwise the flip lands in compressed data)."""
    b = bytearray(blob)
    for _ in range(3):
        pos = b.find(b"\x05", int(rng.integers(8, len(b) - 32)))  # a Message record's opcode
        if pos < 0 or pos + 23 > len(b):
            continue
        t = struct.unpack_from("<Q", b, pos + 1 + 8 + 2 + 4)[0]
        struct.pack_into("<Q", b, pos + 1 + 8 + 2 + 4, (t + int(rng.choice([78 * 3600, 10**9])) * 10**9) % (1 << 64))
    return bytes(b)


def blf_bomb(blob: bytes) -> bytes:
    """``blob``'s header and then four containers that claim and inflate to 64 MiB each
    (also the damage campaign's bomb case)."""
    from vehest_cli.io.blf import CONTAINER, OBJ_BASE

    head = struct.unpack_from("<L", blob, 4)[0]
    zeros = zlib.compress(b"\0" * (64 << 20), 9)
    obj = b""
    for _ in range(4):
        body = CONTAINER.pack(2, 64 << 20) + zeros
        size = OBJ_BASE.size + len(body)
        obj += OBJ_BASE.pack(b"LOBJ", 16, 1, size, 10) + body + b"\0" * (size % 4)
    return blob[:head] + obj


def asc_gz_bomb(asc: bytes) -> bytes:
    head = asc[: asc.index(b"\n", asc.index(b"Begin Triggerblock")) + 1]
    buf = io.BytesIO()
    with gzip.GzipFile(fileobj=buf, mode="wb", compresslevel=9) as g:
        g.write(head)
        chunk = b"\n" * (16 << 20)
        for _ in range(32):
            g.write(chunk)
        line = b"x" * (16 << 20)
        for _ in range(16):
            g.write(line)
        g.write(b"\nEnd TriggerBlock\n")
    return buf.getvalue()


def mcap_bomb(blob: bytes) -> bytes:
    """A Chunk record declaring and inflating to 2 GiB, inserted after the Header record."""
    import zstandard

    raw = io.BytesIO()
    total, piece = 2 << 30, b"\0" * (16 << 20)
    with zstandard.ZstdCompressor(level=19).stream_writer(raw, size=total, closefd=False) as w:
        for _ in range(total // len(piece)):
            w.write(piece)
    data = raw.getvalue()
    comp = b"zstd"
    body = struct.pack("<QQQI", 0, 1, total, 0) + struct.pack("<I", len(comp)) + comp + struct.pack("<Q", len(data)) + data
    rec = b"\x06" + struct.pack("<Q", len(body)) + body
    header_len = struct.unpack_from("<Q", blob, 9)[0]
    at = 8 + 1 + 8 + header_len
    return blob[:at] + rec + blob[at:]


def mutants(base: dict[str, Path], d: Path, per_kind: int, seed: int):
    rng = np.random.default_rng(seed)
    for name, path in base.items():
        blob = path.read_bytes()
        suffix = "".join(path.suffixes[-2:]) if name == "asc_gz" else path.suffix
        raw = gzip.decompress(blob) if name == "asc_gz" else blob
        kinds = [("cut", cut), ("flip", flip), ("hostile", lambda b, r: hostile_field(b, r, name))]
        for kind, fn in kinds:
            for k in range(per_kind):
                m = fn(raw, rng)
                p = d / f"{name}_{kind}_{k}{suffix}"
                p.write_bytes(gzip.compress(m, 1) if name == "asc_gz" else m)
                yield name, kind, p
        for k in range(max(1, per_kind // 3)):
            p = d / f"{name}_wild_{k}{suffix}"
            if name in ("blf", "asc"):
                wild_time_can(path, rng, p)
            elif name == "asc_gz":
                tmp = d / "wild_tmp.asc"
                wild_time_can(base["asc"], rng, tmp)
                p.write_bytes(gzip.compress(tmp.read_bytes(), 1))
            else:
                p.write_bytes(wild_time_mcap(blob, rng))
            yield name, "wild time", p
        bomb = {"blf": lambda: blf_bomb(blob), "asc_gz": lambda: asc_gz_bomb(raw),
                "mcap_json": lambda: mcap_bomb(blob), "mcap_ros2": lambda: mcap_bomb(blob)}.get(name)
        if bomb:
            p = d / f"{name}_bomb{suffix}"
            p.write_bytes(bomb())
            yield name, "bomb", p


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--per-kind", type=int, default=6, help="mutants per format and kind of damage")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--seconds", type=float, default=60.0, help="length of the undamaged demo-bus logs")
    a = ap.parse_args()
    print(f"machine: {os.cpu_count()} cores; python {sys.version.split()[0]}; seed {a.seed}")
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        out = d / "out.parquet"
        base = base_logs(d, a.seconds)
        baseline = {name: run_one(p, out) for name, p in base.items()}
        rows = []
        for name, kind, p in mutants(base, d, a.per_kind, a.seed):
            r = run_one(p, out)
            r.update(name=name, kind=kind, file_kb=p.stat().st_size / 1024, file=p.name)
            rows.append(r)
            p.unlink()
    print("\n| format | undamaged peak MB | mutants | exit 0 | exit 2/3 | other exits | worst peak MB | "
          "worst peak - table MB | worst / undamaged | worst case |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|---:|---|")
    worst_all = None
    for name, b in baseline.items():
        rs = [r for r in rows if r["name"] == name]
        w = max(rs, key=lambda r: r["peak_mb"] - r["table_mb"])
        worst_all = w if worst_all is None or w["peak_mb"] - w["table_mb"] > worst_all["peak_mb"] - worst_all["table_mb"] else worst_all
        codes = [r["rc"] for r in rs]
        print(f"| {name} | {b['peak_mb']:.0f} | {len(rs)} | {codes.count(0)} | {sum(c in (2, 3) for c in codes)} | "
              f"{sum(c not in (0, 2, 3) for c in codes)} | {w['peak_mb']:.0f} | {w['peak_mb'] - w['table_mb']:.0f} | "
              f"{w['peak_mb'] / b['peak_mb']:.2f}x | {w['kind']} ({w['file_kb']:.0f} KB, {w['s']:.1f} s, exit {w['rc']}) |")
    print("\n| kind | mutants | worst peak - table MB | slowest s |")
    print("|---|---:|---:|---:|")
    for kind in dict.fromkeys(r["kind"] for r in rows):
        rs = [r for r in rows if r["kind"] == kind]
        print(f"| {kind} | {len(rs)} | {max(r['peak_mb'] - r['table_mb'] for r in rs):.0f} | {max(r['s'] for r in rs):.1f} |")
    others = [r for r in rows if r["rc"] not in (0, 2, 3)]  # 1 (internal error), a signal or a timeout
    for r in others:
        print(f"exit {r['rc']}: {r['file']}: {r['err']}")
    excess = worst_all["peak_mb"] - worst_all["table_mb"]
    print(f"\nworst mutant: {worst_all['file']} peak {worst_all['peak_mb']:.0f} MB, table {worst_all['table_mb']:.0f} MB, "
          f"beyond the table {excess:.0f} MB (rule: {RULE_MB:.0f} MB): {'met' if excess <= RULE_MB else 'MISSED'}")
    if others or excess > RULE_MB:
        raise SystemExit(1)


if __name__ == "__main__":
    main()
