"""Ingestion speed and memory: whole processes, timed against baselines in the same run.

BLF: a demo-bus log of about 5,000,000 frames (11 messages, 4-8 signals each, one
multiplexed, Intel and Motorola signals, two 29-bit ids, one CAN FD message at 500 Hz).

* ``naive``: python-can BLFReader + cantools decode_message per frame + pandas + parquet
  (benchmarks/naive_blf_pipeline.py)
* ``floor``: only walking the containers and inflating them with zlib (benchmarks/inflate_floor.py)
* ``vehest --dbc``: every signal to a column; ``vehest -c default.yaml``: 22 canonical channels

MCAP: 200,000 IMU messages (sensor_msgs/msg/Imu as ROS 2 CDR, and the same as JSON), against a
loop over the ``mcap`` library's decoded messages into pandas and parquet.

Peak memory is each process's own maximum RSS (``os.wait4`` in ``rss.py``'s launcher).  These machines are noisy:
compare the ratios, which come from the same run.

    python benchmarks/bench_ingest.py [--frames 5000000] [--runs 3] [--naive-runs 1]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "benchmarks"))
from rss import measure_process  # noqa: E402
CACHE = REPO / "benchmarks" / ".cache"
DBC = REPO / "configs" / "vehest_demo.dbc"
CONFIG = REPO / "configs" / "default.yaml"
FRAMES_PER_SECOND = 1050  # of the demo bus


def run(cmd: list[str]) -> tuple[float, float]:
    """Wall time [s] and peak RSS [MB] of one process (through ``rss.py``'s launcher: a child
    forked from this process would count this process's memory too)."""
    r = measure_process(cmd)
    if r["rc"] != 0:
        raise SystemExit(f"failed: {' '.join(cmd)}\n{r['err']}")
    return r["s"], r["peak_mb"]


def measure(cmd: list[str], runs: int) -> dict:
    results = [run(cmd) for _ in range(runs)]
    return {"s": statistics.median(r[0] for r in results), "mb": max(r[1] for r in results), "runs": runs}


def make_blf(frames: int) -> Path:
    path = CACHE / f"demo_{frames}.blf"
    if not path.exists():
        CACHE.mkdir(parents=True, exist_ok=True)
        seconds = frames / FRAMES_PER_SECOND
        subprocess.run([sys.executable, "-m", "vehest_cli.sim.demo_bus", str(path), "--seconds", f"{seconds:.1f}",
                        "--seed", "3"], check=True, stdout=subprocess.DEVNULL)
    return path


def make_imu_mcaps(n: int) -> tuple[Path, Path, Path]:
    """ROS 2 and JSON IMU recordings of n messages at 100 Hz, and a config mapping them."""
    import numpy as np

    cdr, js, cfg = CACHE / f"imu_{n}_ros2.mcap", CACHE / f"imu_{n}_json.mcap", CACHE / "imu.yaml"
    cfg.write_text(
        "channels:\n"
        + "".join(f"  {c}: {{topic: /imu, field: {f}}}\n" for c, f in [
            ("accel_x", "linear_acceleration.x"), ("accel_y", "linear_acceleration.y"),
            ("accel_z_body", "linear_acceleration.z"), ("roll_rate", "angular_velocity.x"),
            ("pitch_rate", "angular_velocity.y"), ("yaw_rate", "angular_velocity.z")]))
    if cdr.exists() and js.exists():
        return cdr, js, cfg
    from mcap.writer import Writer as JsonWriter
    from mcap_ros2.writer import Writer as Ros2Writer

    from vehest_cli.sim.ros2_msgs import IMU

    rng = np.random.default_rng(0)
    vals = rng.normal(size=(n, 6))
    start = 1_767_225_600_000_000_000
    with open(cdr, "wb") as f, open(js, "wb") as g:
        w = Ros2Writer(f)
        schema = w.register_msgdef("sensor_msgs/msg/Imu", IMU)
        jw = JsonWriter(g)
        jw.start()
        jschema = jw.register_schema("sensor_msgs/msg/Imu", "jsonschema", b'{"type": "object"}')
        jch = jw.register_channel("/imu", "json", jschema)
        for k in range(n):
            stamp = start + k * 10_000_000
            msg = {"header": {"stamp": {"sec": stamp // 10**9, "nanosec": stamp % 10**9}, "frame_id": "imu_link"},
                   "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}, "orientation_covariance": [0.0] * 9,
                   "angular_velocity": dict(zip("xyz", vals[k, :3].tolist())),
                   "angular_velocity_covariance": [0.0] * 9,
                   "linear_acceleration": dict(zip("xyz", vals[k, 3:].tolist())),
                   "linear_acceleration_covariance": [0.0] * 9}
            w.write_message("/imu", schema, msg, log_time=stamp, publish_time=stamp)
            jw.add_message(jch, log_time=stamp, publish_time=stamp, data=json.dumps(msg).encode())
        w.finish()
        jw.finish()
    return cdr, js, cfg


NAIVE_MCAP = """
import json, sys
import pandas as pd
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
rows = []
with open(sys.argv[1], "rb") as f:
    reader = make_reader(f, decoder_factories=[DecoderFactory()])
    if sys.argv[3] == "json":
        for _s, _c, m in reader.iter_messages(topics=["/imu"]):
            d = json.loads(m.data)
            rows.append({"t": m.log_time, "ax": d["linear_acceleration"]["x"], "ay": d["linear_acceleration"]["y"],
                         "az": d["linear_acceleration"]["z"], "wx": d["angular_velocity"]["x"],
                         "wy": d["angular_velocity"]["y"], "wz": d["angular_velocity"]["z"]})
    else:
        for _s, _c, m, d in reader.iter_decoded_messages(topics=["/imu"]):
            rows.append({"t": m.log_time, "ax": d.linear_acceleration.x, "ay": d.linear_acceleration.y,
                         "az": d.linear_acceleration.z, "wx": d.angular_velocity.x, "wy": d.angular_velocity.y,
                         "wz": d.angular_velocity.z})
pd.DataFrame(rows).to_parquet(sys.argv[2])
"""


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=5_000_000)
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--naive-runs", type=int, default=1)
    ap.add_argument("--imu-messages", type=int, default=200_000)
    a = ap.parse_args()
    py = sys.executable
    out = CACHE / "out.parquet"
    print(f"machine: {os.cpu_count()} cores; python {sys.version.split()[0]}")

    # -- BLF --------------------------------------------------------------------------------
    big, small = make_blf(a.frames), make_blf(a.frames // 5)
    rows = {
        "naive (python-can + cantools + pandas)": measure(
            [py, str(REPO / "benchmarks" / "naive_blf_pipeline.py"), str(big), str(DBC), str(out)], a.naive_runs),
        "floor (walk + zlib inflate only)": measure([py, str(REPO / "benchmarks" / "inflate_floor.py"), str(big)],
                                                     a.runs),
        "vehest ingest --dbc (all 51 signals)": measure(
            [py, "-m", "vehest_cli.cli", "-q", "ingest", str(big), "--dbc", str(DBC), "-o", str(out)], a.runs),
        "vehest ingest -c default.yaml (22 channels)": measure(
            [py, "-m", "vehest_cli.cli", "-q", "ingest", str(big), "-c", str(CONFIG), "-o", str(out)], a.runs),
    }
    naive, floor = rows["naive (python-can + cantools + pandas)"], rows["floor (walk + zlib inflate only)"]
    print(f"\nBLF, {a.frames:,} frames ({big.stat().st_size / 1e6:.0f} MB), median of runs\n")
    print("| pipeline | runs | wall s | peak MB | naive / this | this / floor | MB vs naive |")
    print("|---|---:|---:|---:|---:|---:|---:|")
    for name, r in rows.items():
        print(f"| {name} | {r['runs']} | {r['s']:.2f} | {r['mb']:.0f} | {naive['s'] / r['s']:.1f}x | "
              f"{r['s'] / floor['s']:.2f}x | {r['mb'] / naive['mb']:.2f} |")

    # memory against log length: it may grow with the output table (8 bytes a value), no more
    print("\nPeak memory against log length (vehest ingest --dbc: 51 signals + t)\n")
    print("| frames | peak MB | output table MB | peak minus table MB |")
    print("|---:|---:|---:|---:|")
    for path, frames in ((small, a.frames // 5), (big, a.frames)):
        r = measure([py, "-m", "vehest_cli.cli", "-q", "ingest", str(path), "--dbc", str(DBC), "-o", str(out)], 1)
        table_mb = 52 * 8 * 100 * frames / FRAMES_PER_SECOND / 1e6
        print(f"| {frames:,} | {r['mb']:.0f} | {table_mb:.0f} | {r['mb'] - table_mb:.0f} |")

    # -- MCAP -------------------------------------------------------------------------------
    cdr, js, cfg = make_imu_mcaps(a.imu_messages)
    naive_script = CACHE / "naive_mcap.py"
    naive_script.write_text(NAIVE_MCAP)
    print(f"\nMCAP, {a.imu_messages:,} sensor_msgs/msg/Imu messages, 6 fields, median of runs\n")
    print("| encoding | naive loop s | vehest s | speed-up | naive MB | vehest MB |")
    print("|---|---:|---:|---:|---:|---:|")
    for label, path, kind in (("ROS 2 CDR", cdr, "cdr"), ("JSON", js, "json")):
        n = measure([py, str(naive_script), str(path), str(out), kind], a.naive_runs)
        v = measure([py, "-m", "vehest_cli.cli", "-q", "ingest", str(path), "-c", str(cfg), "-o", str(out)], a.runs)
        print(f"| {label} | {n['s']:.2f} | {v['s']:.2f} | {n['s'] / v['s']:.1f}x | {n['mb']:.0f} | {v['mb']:.0f} |")


if __name__ == "__main__":
    main()
