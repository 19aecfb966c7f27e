"""Same numbers before and after a change: ``vehest estimate`` on the sample logs with several
pipelines, by the code at a base revision and by the working tree, compared field by field.

Estimates (every number in summary.json, and traces.csv, terrain.csv, impulses.csv,
overview.csv) must agree to 1e-9 relative; notes and warnings are listed when they differ
(wording may change), numbers are counted.  The base revision runs from a temporary git
worktree through the same interpreter (``PYTHONPATH``), so both use the same libraries.

    python benchmarks/compare_outputs.py --base 6a92c29
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import yaml

REPO = Path(__file__).resolve().parents[1]
LOGS = ["sample_logs/ride/mixed_ride.blf", "sample_logs/commute/commute.blf", "sample_logs/demo_drive.blf",
        "sample_logs/demo_drive.mcap"]


def configs(tmp: Path) -> dict[str, Path]:
    """The default config, the default pipeline (no pipeline: section), and a custom order."""
    base = yaml.safe_load((REPO / "configs" / "default.yaml").read_text())
    base["sources"]["dbc"] = [str(REPO / "configs" / "vehest_demo.dbc")]
    out = {"default": Path("configs/default.yaml")}  # each code tree's own (the YAML shape may change)
    nopipe = {k: v for k, v in base.items() if k != "pipeline"}
    custom = {**nopipe, "pipeline": [  # the first releases' shape: every version parses it
        {"prefilter": {"cutoff_hz": 4, "rate_hz": 50}}, {"estimator": "pc_ml", "p": 3},
        {"estimator": "exact_ml", "order": 4, "n_mass": 11, "n_damping": 7}, {"estimator": "rtls", "w": 8.0},
        {"estimator": "ukf", "r": 0.3}, {"estimator": "longitudinal", "memory_s": None}]}
    for name, cfg in (("nopipe", nopipe), ("custom", custom)):
        p = tmp / f"{name}.yaml"
        p.write_text(yaml.safe_dump(cfg))
        out[name] = p
    return out


CASES = [("default", log) for log in LOGS] + [("nopipe", LOGS[0]), ("nopipe", LOGS[1]), ("custom", LOGS[0])]


def run_all(code: Path, out: Path, cfgs: dict[str, Path]) -> None:
    env = {**os.environ, "PYTHONPATH": str(code)}
    for cfg, log in CASES:
        name = f"{cfg}_{Path(log).name.replace('.', '_')}"
        subprocess.run([sys.executable, "-m", "vehest_cli.cli", "-q", "estimate", str(REPO / log), "-c",
                        str(code / cfgs[cfg]), "-o", str(out / name)], env=env, cwd=code, check=True,
                       stdout=subprocess.DEVNULL)


def compare(a, b, path: str, report: dict) -> None:
    if isinstance(a, dict) and isinstance(b, dict):
        for k in sorted(set(a) | set(b)):
            if k not in a or k not in b:
                report["keys"].append(f"{path}.{k}: only {'after' if k in b else 'before'}")
            else:
                compare(a[k], b[k], f"{path}.{k}", report)
    elif isinstance(a, list) and isinstance(b, list) and path.endswith(("notes", "warnings")):
        if a != b:
            report["text"].append(path)
    elif isinstance(a, list) and isinstance(b, list) and len(a) == len(b):
        for i, (x, y) in enumerate(zip(a, b)):
            compare(x, y, f"{path}[{i}]", report)
    elif isinstance(a, (int, float)) and isinstance(b, (int, float)) and not isinstance(a, bool):
        report["numbers"] += 1
        if not (a == b or abs(a - b) <= 1e-9 * max(abs(a), abs(b))):
            report["differ"].append(f"{path}: {a} -> {b}")
    elif a != b and not path.endswith((".model", ".truth", ".source")):
        report["differ"].append(f"{path}: {a!r} -> {b!r}")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--base", required=True, help="git revision to compare the working tree against")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as td:
        tmp = Path(td)
        subprocess.run(["git", "worktree", "add", "-q", "--detach", str(tmp / "base"), args.base], cwd=REPO,
                       check=True)
        try:
            cfgs = configs(tmp)
            run_all(tmp / "base", tmp / "before", cfgs)
            run_all(REPO, tmp / "after", cfgs)
            total = {"numbers": 0, "differ": [], "text": [], "keys": []}
            for d in sorted((tmp / "before").iterdir()):
                e = tmp / "after" / d.name
                compare(json.loads((d / "summary.json").read_text()), json.loads((e / "summary.json").read_text()),
                        d.name, total)
                for f in ("traces.csv", "terrain.csv", "impulses.csv", "overview.csv"):
                    if (d / f).exists() and (d / f).read_text() != (e / f).read_text():
                        total["differ"].append(f"{d.name}/{f} differs")
        finally:
            subprocess.run(["git", "worktree", "remove", "--force", str(tmp / "base")], cwd=REPO, check=False)
    print(f"| runs | numbers compared | numbers differing (> 1e-9 relative) | CSV files differing | "
          f"note/warning lists reworded | keys added or removed |\n|---:|---:|---:|---:|---:|---:|\n"
          f"| {len(CASES)} | {total['numbers']} | {sum(':' in x and 'differs' not in x for x in total['differ'])} "
          f"| {sum('differs' in x for x in total['differ'])} | {len(total['text'])} | {len(total['keys'])} |")
    for line in total["differ"][:20]:
        print("  differs:", line)
    leaves: dict[str, int] = {}
    for line in total["keys"]:
        leaf = line.split(":")[0].rsplit(".", 1)[-1] + " (" + line.split("only ")[-1] + ")"
        leaves[leaf] = leaves.get(leaf, 0) + 1
    if leaves:
        print("keys only on one side: " + ", ".join(f"{k} x{n}" for k, n in sorted(leaves.items())))
    return 1 if total["differ"] else 0


if __name__ == "__main__":
    sys.exit(main())
