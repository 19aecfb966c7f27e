"""``vehest train-terrain``: a labelled folder in, a terrain model folder out."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import ConfigError
from ..io.ingest import read_channels
from .classifier import label, scores, train
from .continuity import road_chains, smooth
from .features import FeatureSettings, axle_pairs, band_for, coherence_columns, level_copies, mask_unresolved
from .labels import check_counts, group_of, label_of, read_labels
from ..predictors import SvmClassifier
from .model import TerrainModel, probe_outputs, save_terrain_model, usable_hz
from .settings import WHEELS, TrainSettings  # noqa: F401 - the settings train-terrain takes
from .trip import ImpulseSettings, analyse, quarter_car


def collect(folder: Path, cfg, ts: TrainSettings, progress=None):
    """Segments of every labelled log: ``(X, y, groups, speeds, band, quarter car, stats, road,
    faster)``;
    ``groups``: each segment's cross-validation group (labels.csv's ``group``, else its log);
    ``road``: (segments, 2) of each segment's start [m] and its chain along the road (a new one
    with each log, and after a segment not trained on: the continuity prior's runs); ``faster``:
    speed factor -> the segments' coherence columns as if driven that much faster (the speed
    copies; empty without coherence)."""
    rows = read_labels(folder)
    qc = quarter_car(cfg.vehicle)
    X, y, groups, speeds, per_log, road = [], [], [], [], [], []
    faster: dict[float, list] = {float(f): [] for f in ts.speed_augment}
    settings = None
    for i, (name, rs) in enumerate(sorted(rows.items())):
        cols, rate, source = read_channels(Path(folder) / name, cfg, ts.channels, ts.rate_hz)
        if settings is None:
            lo, hi = band_for(usable_hz(rate, source, 0.35), ts.max_speed_mps, ts.segment_m)
            settings = FeatureSettings(ts.segment_m, ts.overlap, 0.02, ts.n_bins, lo, hi, ts.min_speed_mps,
                                       ts.max_speed_mps, coherence=ts.coherence and bool(axle_pairs(ts.channels)),
                                       coherence_layout=ts.coherence_layout)
        tt = analyse(cols, rate, qc, settings, ImpulseSettings(enabled=ts.impulses), ts.channels,
                     copy_factors=list(faster) if settings.coherence else ())
        k, used, kept = 0, 0, []
        for at, (t0, t1, x0, x1, v, reason) in enumerate(tt.info):
            if reason:
                continue
            r = rs if not rs[0].by_distance else None
            lab = label_of(rs, t0, t1) if r is not None else label_of(rs, x0, x1)
            if lab is not None and lab not in ts.exclude:
                X.append(tt.X[k])
                for f, rows_f in faster.items():
                    if f in tt.coherence_at:
                        rows_f.append(tt.coherence_at[f][k])
                y.append(lab)
                groups.append(group_of(name, rs))
                speeds.append(v)
                kept.append((at, x0, x1))
                used += 1
            k += 1
        if kept:  # chains numbered on from the previous log's: a new one with each log
            at, x0s, x1s = (np.array(c, float) for c in zip(*kept))
            first = road[-1][1] + 1 if road else 0
            road += [(x, first + c) for x, c in zip(x0s, road_chains(at, x0s, x1s))]
        per_log.append({"file": name, "segments": used, "impulses": len(tt.impulses)})
        if progress:
            progress(i + 1, len(rows))
    if not X:
        raise ConfigError(f"{folder}: no labelled segment to train on (segments of {ts.segment_m:g} m inside "
                          "labels.csv rows, at a speed the model supports)")
    kept = {f: [r for r in rs if r.label not in ts.exclude] for f, rs in rows.items()}
    check_counts(y, kept, ts.min_segments)
    return (np.array(X), np.array(y, dtype=object), np.array(groups), np.array(speeds), settings, qc, per_log,
            np.array(road, float), {f: np.array(c) for f, c in faster.items() if len(c) == len(X)})


def training_copies(X: np.ndarray, speeds: np.ndarray, settings: FeatureSettings, speed_augment, level_db: float,
                    n_level: int, faster: dict | None = None) -> tuple[list[np.ndarray], int]:
    """The augmented copies ``classifier.train`` trains on, and how many of them (the first) its
    novelty gate is fitted on: the speed copies (the coherence columns as if driven faster:
    ``faster[f]`` when given, computed from the segments' spectra by ``collect``, else
    ``features.mask_unresolved``'s approximation from the feature vector), then the level copies
    (``features.level_copies``, kept out of the gate)."""
    faster = faster or {}

    def copy(f: float) -> np.ndarray:
        if float(f) not in faster:
            return mask_unresolved(X, speeds, settings, f)
        out = np.array(X, float, copy=True)
        out[:, coherence_columns(settings)] = faster[float(f)]
        return out

    speed = [copy(f) for f in speed_augment] if settings.coherence else []
    return speed + level_copies(X, settings, level_db, n_level), len(speed)


def train_terrain(folder: Path, cfg, out_dir: Path, ts: TrainSettings, progress_logs=None, progress_fit=None) -> dict:
    from dataclasses import replace

    X, y, groups, speeds, settings, qc, per_log, road, faster = collect(folder, cfg, ts, progress_logs)
    copies, speed_copies = training_copies(X, speeds, settings, ts.speed_augment, ts.level_augment_db, ts.level_copies,
                                           faster)
    gated, search, proba, novelty = train(X, y, groups, ts.n_components, ts.folds, progress=progress_fit,
                                          novelty_quantile=ts.novelty_quantile, copies=copies, threshold=ts.threshold,
                                          gate_copies=speed_copies)
    classes = [str(c) for c in search.classes_]
    notes = []
    if ts.coherence and not settings.coherence:
        notes.append(f"no left-right coherence features: the channels ({', '.join(ts.channels)}) hold no axle's "
                     "two wheels (accel_z_fl with accel_z_fr, or accel_z_rl with accel_z_rr)")
    if len(set(groups)) < 2:
        notes.append("cross-validation could not be grouped (one log, one group): neighbouring segments sit on both "
                     "sides of a split, so its accuracy is optimistic; label more logs, or add a group column")
    # scored as classify labels a trip: the posterior along each held-out log's road (its
    # folds hold whole logs or groups, so a chain never mixes training and test segments)
    own_labels, _ = label(proba, search.classes_, ts.threshold, novelty)
    cv_labels, _ = label(smooth(proba, road[:, 0], road[:, 1], ts.change_m), search.classes_, ts.threshold, novelty)
    from sklearn.metrics import confusion_matrix

    cols = classes + ["unknown"]
    cm = confusion_matrix(y.astype(str), cv_labels.astype(str), labels=cols)[: len(classes)]
    per_class = {c: float(cm[i, i] / max(cm[i].sum(), 1)) for i, c in enumerate(classes)}
    model = TerrainModel(SvmClassifier.from_sklearn(gated), classes, settings, ImpulseSettings(enabled=ts.impulses), qc,
                         list(ts.channels), ts.rate_hz, ts.threshold, change_m=ts.change_m)
    training = {"folder": str(folder), "logs": per_log, "segments": int(len(y)),
                "segments_per_class": {c: int((y == c).sum()) for c in classes},
                "speed_range_mps": [float(speeds.min()), float(speeds.max())],
                "best_params": {k: float(v) for k, v in search.best_params_.items()},
                "cv_folds": len(search.cv), "cv_grouping": _grouping(groups, per_log),
                "coherence": settings.coherence, "speed_augment": list(ts.speed_augment) if speed_copies else [],
                "level_augment_db": ts.level_augment_db if ts.level_copies else 0.0, "level_copies": ts.level_copies,
                "notes": notes, "novelty_quantile": ts.novelty_quantile, "cv": scores(y, cv_labels), "cv_per_class_correct": per_class,
                "change_m": ts.change_m, "cv_each_segment": scores(y, own_labels),
                "cv_confusion": {"rows": classes, "columns": cols, "counts": cm.tolist()},
                "excluded_labels": list(ts.exclude)}
    probe = X[:: max(1, len(X) // 16)][:16]
    path = save_terrain_model(out_dir, replace(model), training, probe, probe_outputs(gated, probe))
    return {"model": str(path), "band_cpm": [settings.band_lo, settings.band_hi], **training}


def _grouping(groups: np.ndarray, per_log: list[dict]) -> str:
    """What the cross-validation held out together."""
    n = len(set(groups))
    if n < 2:
        return "segments (ungrouped)"
    return f"{n} logs" if set(groups) <= {r["file"] for r in per_log} else f"{n} groups (labels.csv group column)"
