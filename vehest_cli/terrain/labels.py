"""``labels.csv`` of a labelled folder: ``file,t_start,t_end,label`` (seconds since the log's
first frame), optionally ``x_start_m,x_end_m`` instead of times (distance since the start),
and optionally ``group`` (the vehicle, or whatever the model must generalise over: training's
cross-validation holds whole groups out; default: each log its own group).

Checked before anything is read: every file exists inside the folder (a ``../``, an absolute
path or a link out of it is refused: a labels.csv from elsewhere cannot make training read
other files), times are numbers with ``t_end > t_start``, a file's rows do not overlap; errors
name the exact rows (line numbers).  The file is UTF-8 (with or without the BOM Excel
writes).  Classes with too few segments are refused after segmentation (``check_counts``).
"""

from __future__ import annotations

import csv
import io
from dataclasses import dataclass
from pathlib import Path

from ..errors import ConfigError


@dataclass(frozen=True)
class LabelRow:
    line: int
    file: str
    start: float
    end: float
    label: str
    by_distance: bool = False
    group: str = ""


def read_labels(folder: Path) -> dict[str, list[LabelRow]]:
    path = Path(folder) / "labels.csv"
    if not path.is_file():
        raise ConfigError(f"{folder}: no labels.csv (columns file,t_start,t_end,label; times in seconds since "
                          "each log's first frame)")
    try:
        text = path.read_bytes().decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        line = path.read_bytes()[: exc.start].count(b"\n") + 1
        raise ConfigError(f"{path}: line {line} is not UTF-8 text (save the file as UTF-8, e.g. 'CSV UTF-8' "
                          "in Excel)") from None
    root = Path(folder).resolve()
    with io.StringIO(text, newline="") as fh:
        reader = csv.DictReader(fh)
        cols = set(reader.fieldnames or [])
        by_distance = not {"t_start", "t_end"} <= cols and {"x_start_m", "x_end_m"} <= cols
        need = {"file", "label"} | ({"x_start_m", "x_end_m"} if by_distance else {"t_start", "t_end"})
        if not need <= cols:
            raise ConfigError(f"{path}: needs the columns file,t_start,t_end,label (or x_start_m,x_end_m); "
                              f"has {','.join(reader.fieldnames or [])}")
        rows, errors = [], []
        a, b = ("x_start_m", "x_end_m") if by_distance else ("t_start", "t_end")
        for i, r in enumerate(reader, start=2):
            try:
                s, e = float(r[a]), float(r[b])
            except (TypeError, ValueError):
                errors.append(f"line {i}: {a}/{b} {r[a]!r}, {r[b]!r} are not numbers")
                continue
            if not e > s:
                errors.append(f"line {i}: {b} {e:g} is not after {a} {s:g}")
                continue
            if not (r["label"] or "").strip():
                errors.append(f"line {i}: empty label")
                continue
            target = (Path(folder) / (r["file"] or "")).resolve()
            if Path(r["file"] or "").is_absolute() or not target.is_relative_to(root):
                errors.append(f"line {i}: {r['file']!r} is outside the folder (give a path inside {folder})")
                continue
            if not target.is_file():
                errors.append(f"line {i}: {r['file']} is not in {folder}")
                continue
            rows.append(LabelRow(i, r["file"], s, e, r["label"].strip(), by_distance, (r.get("group") or "").strip()))
    out: dict[str, list[LabelRow]] = {}
    for row in rows:
        out.setdefault(row.file, []).append(row)
    for f, rs in out.items():
        rs.sort(key=lambda r: r.start)
        if len({r.group for r in rs}) > 1:
            errors.append(f"lines {', '.join(str(r.line) for r in rs)}: {f} has more than one group "
                          f"({', '.join(sorted({r.group or '(empty)' for r in rs}))}); a log belongs to one group")
        for p, q in zip(rs, rs[1:]):
            if q.start < p.end:
                errors.append(f"lines {p.line} and {q.line}: {f} rows overlap ({p.start:g}-{p.end:g} and "
                              f"{q.start:g}-{q.end:g})")
    if errors:
        raise ConfigError(f"{path}: " + "; ".join(errors[:10]) + (f" (and {len(errors) - 10} more)"
                                                                   if len(errors) > 10 else ""))
    if not out:
        raise ConfigError(f"{path}: no rows")
    return out


def group_of(file: str, rows: list[LabelRow]) -> str:
    """The cross-validation group of a log: its rows' ``group``, or the log itself."""
    return rows[0].group or file


def label_of(rows: list[LabelRow], start: float, end: float) -> str | None:
    """The label of a segment lying entirely inside one row (else None: not used)."""
    for r in rows:
        if r.start <= start and end <= r.end:
            return r.label
    return None


def check_counts(labels: list[str], rows: dict[str, list[LabelRow]], minimum: int) -> None:
    from collections import Counter

    count = Counter(labels)
    by_class: dict[str, list[int]] = {}
    for rs in rows.values():
        for r in rs:
            by_class.setdefault(r.label, []).append(r.line)
    few = [f"{c} ({count.get(c, 0)} segments; labels.csv lines {', '.join(map(str, lines))})"
           for c, lines in sorted(by_class.items()) if count.get(c, 0) < minimum]
    if few:
        raise ConfigError(f"labels.csv: classes with fewer than {minimum} segments to train on: " + "; ".join(few)
                          + "; label more driving, shorten segment_m, or drop the class")
