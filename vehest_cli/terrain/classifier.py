"""The terrain classifier: one scikit-learn pipeline (Ward and Iagnemma, section 4;
ALGORITHMS.md section 6.5-6.6).

    PCA (n_components, whitened) -> MaxAbsScaler (each feature to [-1, 1] by its training
    maximum) -> SVC (RBF) with probabilities by Platt scaling (``CalibratedClassifierCV``,
    sigmoid, what ``SVC(probability=True)`` did before scikit-learn 1.9 deprecated it)

with ``C`` and ``gamma`` chosen by ``GridSearchCV`` over stratified k-fold cross-validation
(folds grouped by log when there are enough logs, so a log's neighbouring segments never sit
on both sides of a split).  Labels whose best probability is below ``threshold`` (0.65)
become ``unknown``.
"""

from __future__ import annotations

import numpy as np

UNKNOWN = "unknown"
DEFAULT_GRID = {"svm__estimator__C": [1.0, 10.0, 100.0, 1000.0], "svm__estimator__gamma": [0.01, 0.03, 0.1, 0.3, 1.0]}


def make_pipeline(n_components: int, n_features: int):
    from sklearn.decomposition import PCA
    from sklearn.pipeline import Pipeline
    from sklearn.preprocessing import MaxAbsScaler
    from sklearn.calibration import CalibratedClassifierCV
    from sklearn.svm import SVC

    svm = CalibratedClassifierCV(SVC(kernel="rbf"), method="sigmoid", ensemble=False, cv=3)
    return Pipeline([("pca", PCA(n_components=min(n_components, n_features), whiten=True)),
                     ("scale", MaxAbsScaler()), ("svm", svm)])


def _splitter(y: np.ndarray, groups: np.ndarray | None, folds: int):
    from sklearn.model_selection import StratifiedGroupKFold, StratifiedKFold

    if groups is not None and len(set(groups)) >= folds:
        return StratifiedGroupKFold(folds, shuffle=True, random_state=0), groups
    return StratifiedKFold(folds, shuffle=True, random_state=0), None


def train(X: np.ndarray, y: np.ndarray, groups: np.ndarray | None = None, n_components: int = 10, folds: int = 5,
          grid: dict | None = None, progress=None):
    """``(fitted GridSearchCV, cross-validated probabilities of the best model)``."""
    from sklearn.metrics import accuracy_score
    from sklearn.model_selection import GridSearchCV, cross_val_predict

    grid = grid or DEFAULT_GRID
    cv, g = _splitter(y, groups, folds)
    n_fits = folds * int(np.prod([len(v) for v in grid.values()])) + folds
    done = [0]

    def scorer(est, Xs, ys):  # accuracy, ticking the progress bar once per fold fit
        done[0] += 1
        if progress:
            progress(done[0], n_fits)
        return accuracy_score(ys, est.predict(Xs))

    search = GridSearchCV(make_pipeline(n_components, X.shape[1]), grid, cv=cv, scoring=scorer, refit=True,
                          n_jobs=1, error_score="raise")
    search.fit(X, y, groups=g)
    best = make_pipeline(n_components, X.shape[1]).set_params(**search.best_params_)
    proba = cross_val_predict(best, X, y, groups=g, cv=cv, method="predict_proba")
    if progress:
        progress(n_fits, n_fits)
    return search, proba


def label(proba: np.ndarray, classes, threshold: float = 0.65) -> tuple[np.ndarray, np.ndarray]:
    """(labels with ``unknown`` below the threshold, best probability)."""
    classes = np.asarray(classes, dtype=object)
    if proba.size == 0:
        return np.array([], dtype=object), np.array([])
    best = proba.argmax(axis=1)
    p = proba[np.arange(proba.shape[0]), best]
    out = classes[best].copy()
    out[p < threshold] = UNKNOWN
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
