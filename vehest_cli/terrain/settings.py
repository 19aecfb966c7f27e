"""The settings of ``vehest train-terrain``, and their defaults (the one place they live: the
command's options default to these).  Standard library only, so the CLI imports it cheaply."""

from __future__ import annotations

from dataclasses import dataclass, field

WHEELS = ("accel_z_fl", "accel_z_fr", "accel_z_rl", "accel_z_rr")
DEFAULT_CHANGE_M = 250.0  # the continuity prior's mean distance between surface changes [m] (continuity.py)


@dataclass
class TrainSettings:
    channels: list[str] = field(default_factory=lambda: list(WHEELS))
    rate_hz: float = 500.0
    segment_m: float = 8.0
    overlap: float = 0.0
    n_bins: int = 12
    max_speed_mps: float = 33.0
    min_speed_mps: float = 2.0
    impulses: bool = True
    threshold: float = 0.65
    n_components: int = 10
    folds: int = 5
    min_segments: int = 10
    novelty_quantile: float | None = 0.999
    exclude: list[str] = field(default_factory=list)
    coherence: bool = True  # left-right coherence features, when the channels hold an axle's two wheels
    coherence_layout: int = 2  # features.coherence_bands: 2 uses each band above the fixed one as far as the speed resolves
    # training copies of each segment as if driven this many times faster (features.mask_unresolved)
    speed_augment: list[float] = field(default_factory=lambda: [1.5, 2.5])
    # training copies of each segment through an unknown gain of this sd [dB] (features.level_copies)
    level_augment_db: float = 3.0
    level_copies: int = 1
    change_m: float = DEFAULT_CHANGE_M  # stored in the model; 0: each segment on its own
