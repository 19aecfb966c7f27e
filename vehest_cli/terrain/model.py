"""Terrain model folders (``vehest train-terrain``) and classifying a trip with one.

``model.json`` (schema ``vehest.terrain-model/1``, written by ``vehest_cli/artifacts.py``;
the classifier itself is ``model.npz``, ``predictors.SvmClassifier``'s arrays, never a pickle):
library versions, classes, feature and impulse settings, the quarter-car values the profile
was computed with, the accelerometer channels and rate, the probability threshold, training
statistics (logs, segments per class, cross-validated confusion matrix).  A model whose
quarter-car values differ from the config's vehicle still loads, with a warning (the profile
scales differently, so the classes may shift): the user may classify another car on purpose.
"""

from __future__ import annotations

from dataclasses import MISSING, dataclass, field, fields, replace
from pathlib import Path

import numpy as np
from pydantic import ValidationError as PydanticValidationError

from ..artifacts import ArtifactError, check_probe, load_arrays, read_meta, save
from ..predictors import ArraysError, SvmClassifier
from ..vehicles import QuarterCarParams
from .classifier import UNKNOWN, label
from .continuity import DEFAULT_CHANGE_M, road_chains, smooth
from .features import FeatureSettings
from .quarter_car import QuarterCar
from .trip import ImpulseSettings, TripTerrain

SCHEMA = "vehest.terrain-model/1"
WHAT = "terrain model"
RETRAIN = "retrain with vehest train-terrain"


@dataclass
class TerrainModel:
    classifier: SvmClassifier
    classes: list[str]
    features: FeatureSettings
    impulses: ImpulseSettings
    quarter_car: QuarterCar
    channels: list[str] = field(default_factory=lambda: ["accel_z_fl"])
    rate_hz: float = 500.0
    threshold: float = 0.65
    source: str = ""
    notes: list[str] = field(default_factory=list)
    change_m: float = DEFAULT_CHANGE_M  # the continuity prior (continuity.py); 0: each segment on its own


def probe_outputs(classifier, X: np.ndarray) -> np.ndarray:
    """What the probe records: the class probabilities and the novelty, per row."""
    return np.column_stack([classifier.predict_proba(X), classifier.novelty(X)])


def save_terrain_model(out_dir: Path, model: TerrainModel, training: dict, probe_X: np.ndarray,
                       probe_out: np.ndarray) -> Path:
    """``probe_out``: ``probe_outputs`` of the fitted scikit-learn classifier (what the arrays
    must reproduce when loaded)."""
    from dataclasses import asdict

    meta = {"classes": list(model.classes), "features": model.features.as_dict(),
            "impulses": asdict(model.impulses), "quarter_car": model.quarter_car.as_dict(),
            "channels": list(model.channels), "rate_hz": model.rate_hz, "threshold": model.threshold,
            "change_m": model.change_m, "training": training}
    return save(out_dir, SCHEMA, meta, model.classifier.arrays(), probe_X, probe_out)


# bounds on what a model.json may ask for (a hostile one could ask for gigabytes)
TOP_LIMITS = {"rate_hz": (1.0, 20_000.0), "threshold": (0.0, 1.0), "change_m": (0.0, 1e7)}
FEATURE_LIMITS = {"n_bins": (1, 256), "coherence_layout": (1, 2), "segment_m": (0.5, 200.0), "dx": (0.001, 1.0),
                  "overlap": (0.0, 0.95)}


def _number(v, where: str, lo=None, hi=None, integer=False) -> None:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or (integer and not float(v).is_integer()):
        raise ValueError(f"{where}: {v!r} is not a {'whole ' if integer else ''}number")
    if lo is not None and not lo <= v <= hi:
        raise ValueError(f"{where}: {v!r} outside {lo:g}-{hi:g}")


# feature settings added after models were first shipped (default when absent)
LATER_FEATURES = ("coherence", "coherence_layout")


def _settings(raw, cls, where: str, required: bool, limits: dict | None = None, later=()) -> None:
    """``raw`` has exactly the fields of the dataclass ``cls`` (all of them when ``required``,
    but for the ``later`` ones, which older models lack), each of the default's type, numbers
    within ``limits``."""
    limits = limits or {}
    if not isinstance(raw, dict):
        raise ValueError(f"{where}: expected a mapping, got {type(raw).__name__}")
    names = {f.name: f for f in fields(cls)}
    for k in raw:
        if k not in names:
            raise ValueError(f"{where}.{k}: unknown key (known: {', '.join(names)})")
    for name, f in names.items():
        if name not in raw:
            if (required and name not in later) or f.default is MISSING:
                raise ValueError(f"{where}.{name}: missing")
            continue
        v = raw[name]
        if isinstance(f.default, bool):
            if not isinstance(v, bool):
                raise ValueError(f"{where}.{name}: {v!r} is not true or false")
        else:
            _number(v, f"{where}.{name}", *limits.get(name, (None, None)), integer=isinstance(f.default, int))
            if name not in limits and f.default is not MISSING and isinstance(f.default, (int, float)) \
                    and f.default > 0 and v <= 0:
                raise ValueError(f"{where}.{name}: {v!r} must be > 0")


def check_meta(meta: dict) -> None:
    """model.json against what train-terrain writes; ``ValueError`` naming the key."""
    for key in ("classes", "features", "impulses", "quarter_car"):
        if key not in meta:
            raise ValueError(f"{key}: missing")
    classes = meta["classes"]
    if not isinstance(classes, list) or not classes or not all(isinstance(c, str) and c for c in classes):
        raise ValueError("classes: expected a non-empty list of labels")
    _settings(meta["features"], FeatureSettings, "features", required=True, limits=FEATURE_LIMITS,
              later=LATER_FEATURES)
    _settings(meta["impulses"], ImpulseSettings, "impulses", required=False)
    _settings(meta["quarter_car"], QuarterCar, "quarter_car", required=True)
    try:  # masses, rates and dampings positive: the vehicle section's own rules
        QuarterCarParams.model_validate(meta["quarter_car"])
    except PydanticValidationError as exc:
        err = exc.errors()[0]
        raise ValueError(f"quarter_car.{err['loc'][0]}: {err['msg']}") from None
    ch = meta.get("channels", ["accel_z_fl"])
    if not isinstance(ch, list) or not 1 <= len(ch) <= 8 or not all(isinstance(c, str) for c in ch):
        raise ValueError("channels: expected a list of 1-8 channel names")
    for key in ("rate_hz", "threshold", "change_m"):
        if key in meta:
            _number(meta[key], key, *TOP_LIMITS[key])
            if key == "rate_hz" and meta[key] <= 0:
                raise ValueError("rate_hz: must be > 0")


def _checked_meta(path: Path) -> tuple[Path, dict]:
    """model.json's path and its contents, checked (``check_meta``)."""
    mj, meta = read_meta(path, SCHEMA, WHAT)
    try:
        check_meta(meta)
    except ValueError as exc:
        raise ArtifactError(f"{WHAT}: {mj}: {exc}; retrain with vehest train-terrain") from None
    return mj, meta


def model_reads(path: Path) -> tuple[list[str], float]:
    """``(channels, rate_hz)`` the model at ``path`` reads, from its checked model.json alone
    (``ArtifactError`` when it is unusable)."""
    _, meta = _checked_meta(path)
    return list(meta.get("channels", ["accel_z_fl"])), float(meta.get("rate_hz", 500.0))


def load_terrain_model(path: Path, qc: QuarterCar | None = None) -> TerrainModel:
    """The model folder at ``path``: model.json checked first (``check_meta``), then its
    classifier loaded."""
    mj, meta = _checked_meta(path)
    try:
        est = SvmClassifier(meta["classes"], load_arrays(mj, meta, WHAT, RETRAIN))
    except ArraysError as exc:
        raise ArtifactError(f"{WHAT}: {mj.parent / 'model.npz'}: {exc}; {RETRAIN}") from None
    n_features = FeatureSettings(**meta["features"]).n_features
    if est.n_features != n_features:
        raise ArtifactError(f"{WHAT}: {mj}: the classifier takes {est.n_features} features, the feature settings "
                            f"give {n_features}; {RETRAIN}")
    check_probe(lambda X: probe_outputs(est, X), meta, mj, WHAT, RETRAIN)
    notes = []
    feats = FeatureSettings(**meta["features"])
    mqc = QuarterCar(**meta["quarter_car"])
    if qc is not None and qc != mqc:
        diff = ", ".join(f"{k} model {v:g} / config {getattr(qc, k):g}" for k, v in mqc.as_dict().items()
                         if getattr(qc, k) != v)
        notes.append(f"the terrain model's quarter car differs from the config's vehicle ({diff}): "
                     "the profile is computed with the model's values; retrain for this vehicle if labels look wrong")
    return TerrainModel(est, list(meta["classes"]), feats, ImpulseSettings(**meta["impulses"]), mqc,
                        list(meta.get("channels", ["accel_z_fl"])), float(meta.get("rate_hz", 500.0)),
                        float(meta.get("threshold", 0.65)), str(path), notes,
                        float(meta.get("change_m", DEFAULT_CHANGE_M)))


def usable_hz(table_rate_hz: float, source_rate_hz: float | None, fraction: float) -> float:
    """Temporal bandwidth the accelerometer column resolves: the table's anti-alias filter and
    the sensor's own sampling."""
    hz = fraction * table_rate_hz
    if source_rate_hz:
        hz = min(hz, 0.4 * source_rate_hz)
    return hz


def trip_settings(model: TerrainModel, table_rate_hz: float, source_rate_hz: float | None) -> tuple[FeatureSettings, str | None]:
    """The model's feature settings, with the top speed lowered when this trip's accelerometer
    does not resolve the model's band at the model's top speed."""
    s = model.features
    vmax = usable_hz(table_rate_hz, source_rate_hz, s.usable_fraction) / s.band_hi
    if vmax < s.max_speed_mps:
        return replace(s, max_speed_mps=vmax), (f"the accelerometer ({table_rate_hz:g} Hz table"
                                                 + (f", {source_rate_hz:.0f} Hz sensor" if source_rate_hz else "")
                                                 + f") resolves the model's band only up to {vmax:.1f} m/s; faster "
                                                 "segments are unknown")
    return s, None


def classify(model: TerrainModel, tt: TripTerrain) -> list[dict]:
    """One row per segment: t_start, t_end, x_start_m, x_end_m, label, probability, reason, and
    the segment's own label and probability before the continuity prior (``continuity.py``;
    ``label`` and ``probability`` are the posterior's, equal to the segment's own with
    ``change_m`` 0)."""
    n = tt.X.shape[0]
    labels, probs = np.array([]), np.array([])
    own_labels, own_probs = labels, probs
    if n:
        nov = model.classifier.novelty(tt.X)
        proba = model.classifier.predict_proba(tt.X)
        own_labels, own_probs = label(proba, model.classifier.classes_, model.threshold, nov)
        classified = [(x0, x1, i) for i, (_t0, _t1, x0, x1, _v, reason) in enumerate(tt.info) if not reason]
        x0s, x1s, at = (np.array(c, float) for c in zip(*classified))
        post = smooth(proba, x0s, road_chains(at, x0s, x1s), model.change_m)
        labels, probs = label(post, model.classifier.classes_, model.threshold, nov)
    rows, k = [], 0
    for t0, t1, x0, x1, _v, reason in tt.info:
        if reason:
            rows.append({"t_start": t0, "t_end": t1, "x_start_m": x0, "x_end_m": x1, "label": UNKNOWN,
                         "probability": None, "reason": reason, "segment_label": UNKNOWN,
                         "segment_probability": None})
            continue
        p = float(probs[k])
        reason = "" if labels[k] != UNKNOWN else ("novel" if p >= model.threshold else "low_probability")
        rows.append({"t_start": t0, "t_end": t1, "x_start_m": x0, "x_end_m": x1, "label": str(labels[k]),
                     "probability": p, "reason": reason, "segment_label": str(own_labels[k]),
                     "segment_probability": float(own_probs[k])})
        k += 1
    return rows


def fractions(rows: list[dict]) -> dict[str, float]:
    if not rows:
        return {}
    labs = [r["label"] for r in rows]
    return {c: round(labs.count(c) / len(labs), 4) for c in sorted(set(labs))}
