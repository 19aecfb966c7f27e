"""The terrain classifier: one scikit-learn pipeline (Ward and Iagnemma, section 4;
ALGORITHMS.md section 6.5-6.6).

    PCA (n_components, whitened) -> MaxAbsScaler (each feature to [-1, 1] by its training
    maximum) -> SVC (RBF) with probabilities by Platt scaling (``CalibratedClassifierCV``,
    sigmoid, what ``SVC(probability=True)`` did before scikit-learn 1.9 deprecated it)

with ``C`` and ``gamma`` chosen by ``GridSearchCV`` over stratified k-fold cross-validation,
folds grouped (by log, or by labels.csv's ``group`` column, e.g. the vehicle) whenever there
are two groups or more, so a log's neighbouring segments, or one vehicle's, never sit on both
sides of a split and the cross-validated accuracy predicts a new vehicle's (issue 17).  Labels whose best probability is below ``threshold`` (0.65)
become ``unknown``.

Beyond the paper, a **novelty gate**: the SVM's probabilities say which trained class a
segment is closest to, not whether it is like any of them, so an untrained terrain (grass,
never shown) was called gravel with confidence.  Each class gets a Gaussian in the
pipeline's whitened space; a segment whose squared Mahalanobis distance to every class
exceeds the chi-square ``novelty_quantile`` (0.999) of the space's dimension is ``unknown``.
"""

from __future__ import annotations

import numpy as np

UNKNOWN = "unknown"
DEFAULT_GRID = {"svm__estimator__C": [1.0, 10.0, 100.0, 1000.0], "svm__estimator__gamma": [0.01, 0.03, 0.1, 0.3, 1.0]}


def make_pipeline(n_components: int, n_features: int):
    from sklearn.calibration import CalibratedClassifierCV
    from sklearn.decomposition import PCA
    from sklearn.pipeline import Pipeline
    from sklearn.preprocessing import MaxAbsScaler
    from sklearn.svm import SVC

    svm = CalibratedClassifierCV(SVC(kernel="rbf"), method="sigmoid", ensemble=False, cv=3)
    return Pipeline([("pca", PCA(n_components=min(n_components, n_features), whiten=True)),
                     ("scale", MaxAbsScaler()), ("svm", svm)])


class GatedClassifier:
    """The fitted pipeline and its novelty gate, as trained (a model folder stores it as arrays:
    ``predictors.SvmClassifier.from_sklearn``; the pickles of earlier versions hold this class,
    which ``vehest convert-model`` reads)."""

    def __init__(self, pipeline, novelty_quantile: float | None = 0.999):
        self.pipeline = pipeline
        self.novelty_quantile = novelty_quantile

    @property
    def classes_(self):
        return self.pipeline.classes_

    def fit_gate(self, X: np.ndarray, y: np.ndarray) -> "GatedClassifier":
        from scipy.stats import chi2

        T = self.pipeline[:-1].transform(X)
        self.gate_ = []
        for c in self.pipeline.classes_:
            Tc = T[y == c]
            cov = np.cov(Tc.T) + 1e-6 * np.eye(T.shape[1])
            self.gate_.append((Tc.mean(axis=0), np.linalg.inv(cov)))
        self.limit_ = float(chi2.ppf(self.novelty_quantile, T.shape[1])) if self.novelty_quantile else np.inf
        return self

    def predict_proba(self, X: np.ndarray) -> np.ndarray:
        return self.pipeline.predict_proba(X)

    def novelty(self, X: np.ndarray) -> np.ndarray:
        """Smallest squared Mahalanobis distance to a class, over the gate's limit (> 1: novel)."""
        T = self.pipeline[:-1].transform(X)
        d2 = [np.einsum("ij,jk,ik->i", T - mu, ci, T - mu) for mu, ci in self.gate_]
        return np.min(d2, axis=0) / self.limit_


def _splitter(y: np.ndarray, groups: np.ndarray | None, folds: int):
    """Folds grouped whenever there are at least two groups (``min(folds, groups)`` folds: a
    group, a log or a vehicle, never sits on both sides of a split); with one group the
    segments are split ungrouped, which overstates accuracy (``cv_grouping`` says so)."""
    from sklearn.model_selection import StratifiedGroupKFold, StratifiedKFold

    n_groups = len(set(groups)) if groups is not None else 0
    if n_groups >= 2:
        return StratifiedGroupKFold(min(folds, n_groups), shuffle=True, random_state=0), groups
    return StratifiedKFold(folds, shuffle=True, random_state=0), None


def _augmented_splits(splits, n: int, copies: int):
    """Each fold's training rows with their ``copies`` augmented versions (rows ``i + j n``);
    its test rows the originals only, so a fold is never scored on copies of what it trained on."""
    return [(np.concatenate([tr + j * n for j in range(copies + 1)]), te) for tr, te in splits]


def train(X: np.ndarray, y: np.ndarray, groups: np.ndarray | None = None, n_components: int = 10, folds: int = 5,
          grid: dict | None = None, progress=None, novelty_quantile: float | None = 0.999,
          copies: list[np.ndarray] = (), threshold: float = 0.65, gate_copies: int | None = None):
    """``(GatedClassifier on all data, GridSearchCV, cross-validated probabilities and novelty
    of the best settings)``.  ``copies``: augmented versions of ``X`` (row for row, e.g.
    ``features.mask_unresolved``), trained on with their originals and never scored; the novelty
    gate is fitted on the originals and the first ``gate_copies`` of them (``None``: all).  The
    level copies (``features.level_copies``) teach the SVM that a class's level varies between
    cars, but fitted into the gate they widened every class's Gaussian until the untrained grass
    passed it (own simulator: 71 -> 39 % unknown; 76 % without them in the gate, the randomised
    benchmark's accuracy unchanged).  The grid
    search scores what the model will be judged by: the share of segments labelled correctly
    with labels below ``threshold`` counted as unknown (plain accuracy preferred settings whose
    probabilities were too flat to pass the threshold on new vehicles)."""
    from sklearn.base import clone
    from sklearn.model_selection import GridSearchCV

    grid = grid or DEFAULT_GRID
    cv, g = _splitter(y, groups, folds)
    n = len(y)
    splits = _augmented_splits(list(cv.split(X, y, g)), n, len(copies))
    folds = len(splits)
    Xa = np.vstack([X, *copies]) if len(copies) else X
    ya = np.concatenate([y] * (len(copies) + 1))
    n_fits = folds * int(np.prod([len(v) for v in grid.values()])) + folds
    done = [0]

    def scorer(est, Xs, ys):  # correct after the threshold, ticking the progress bar once per fold fit
        done[0] += 1
        if progress:
            progress(done[0], n_fits)
        labels, _ = label(est.predict_proba(Xs), est.classes_, threshold)
        return float(np.mean(labels == np.asarray(ys, dtype=object)))

    search = GridSearchCV(make_pipeline(n_components, X.shape[1]), grid, cv=splits, scoring=scorer, refit=True,
                          n_jobs=1, error_score="raise")
    search.fit(Xa, ya)
    best = make_pipeline(n_components, X.shape[1]).set_params(**search.best_params_)
    classes = list(search.classes_)
    proba = np.zeros((n, len(classes)))
    novelty = np.zeros(n)
    gate_rows = n * (1 + (len(copies) if gate_copies is None else min(gate_copies, len(copies))))
    for tr, te in splits:  # the gate refitted per fold too: an honest estimate
        gt = tr[tr < gate_rows]
        fold = GatedClassifier(clone(best).fit(Xa[tr], ya[tr]), novelty_quantile).fit_gate(Xa[gt], ya[gt])
        cols = [classes.index(c) for c in fold.classes_]
        proba[np.ix_(te, cols)] = fold.predict_proba(X[te])
        novelty[te] = fold.novelty(X[te])
        done[0] += 1
        if progress:
            progress(done[0], n_fits)
    final = GatedClassifier(search.best_estimator_, novelty_quantile).fit_gate(Xa[:gate_rows], ya[:gate_rows])
    return final, search, proba, novelty


def label(proba: np.ndarray, classes, threshold: float = 0.65, novelty: np.ndarray | None = None
          ) -> tuple[np.ndarray, np.ndarray]:
    """(labels with ``unknown`` below the threshold or beyond the novelty gate, best probability)."""
    classes = np.asarray(classes, dtype=object)
    if proba.size == 0:
        return np.array([], dtype=object), np.array([])
    best = proba.argmax(axis=1)
    p = proba[np.arange(proba.shape[0]), best]
    out = classes[best].copy()
    out[p < threshold] = UNKNOWN
    if novelty is not None:
        out[novelty > 1.0] = UNKNOWN
    return out, p


def scores(truth, predicted) -> dict:
    """Correct / unknown / wrong fractions and correct among labelled (the paper's table)."""
    truth, predicted = np.asarray(truth, dtype=object), np.asarray(predicted, dtype=object)
    n = max(truth.size, 1)
    unk = predicted == UNKNOWN
    correct = (predicted == truth) & ~unk
    labelled = max(int((~unk).sum()), 1)
    return {"segments": int(truth.size), "correct": float(correct.sum() / n), "unknown": float(unk.sum() / n),
            "wrong": float((~correct & ~unk).sum() / n), "correct_of_labelled": float(correct.sum() / labelled)}
