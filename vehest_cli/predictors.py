"""Fitted models as plain arrays, predicting with numpy: what model folders store instead of
pickles (a pickle runs code when it is loaded; arrays cannot).

Each predictor is built from the fitted scikit-learn object once (``from_sklearn``, at
training or by ``vehest convert-model``), written as named float arrays (``arrays()``) and
rebuilt from them (``from_arrays``, which checks every shape against the others, so a
hostile or damaged file is refused instead of broadcasting into nonsense).  The equations
are scikit-learn's own, and the tests check the arrays reproduce the fitted objects'
outputs to rounding:

* ``SvmClassifier`` (the terrain classifier, Ward and Iagnemma section 4): PCA with
  whitening ``T = (X - mean) V^T / max(sqrt(lambda), eps)``; MaxAbsScaler ``S = T / s``;
  an RBF SVM's one-vs-one decisions (libsvm)
  ``d_ij(x) = sum_{k in i} a_{j-1,k} K(x, v_k) + sum_{k in j} a_{i,k} K(x, v_k) + b_ij``,
  ``K(x, v) = exp(-gamma |x - v|^2)``, turned into one-vs-rest scores
  (``votes + c / (3 (|c| + 1))``, c the summed confidences; binary: ``-d_01``); Platt
  scaling per class ``p_c = 1 / (1 + exp(A_c f_c + B_c))``, normalised to sum 1 (binary:
  ``p_0 = 1 - p_1``); and the novelty gate: a Gaussian per class in the whitened, scaled
  space, ``min_c (T - mu_c)^T P_c (T - mu_c) / limit``.
* ``MlpRegressor`` (the hybrid longitudinal model's network, Randon et al.): input
  standardisation, ReLU layers ``h = max(0, h W + b)``, a linear output, and the target
  standardisation undone.
"""

from __future__ import annotations

import numpy as np


class ArraysError(ValueError):
    """Arrays that do not form the model (names the array and the shape expected)."""


def _need(arrays: dict, name: str, ndim: int) -> np.ndarray:
    if name not in arrays:
        raise ArraysError(f"array {name!r} missing")
    a = np.asarray(arrays[name])
    if a.ndim != ndim or a.dtype.kind not in "fi":
        raise ArraysError(f"array {name!r}: expected {ndim}-d numbers, got {a.ndim}-d {a.dtype}")
    a = a.astype(np.float64, copy=False)
    if not np.isfinite(a).all():
        raise ArraysError(f"array {name!r}: not all finite")
    return a


def _shape(name: str, a: np.ndarray, want: tuple) -> None:
    if a.shape != want:
        raise ArraysError(f"array {name!r}: shape {a.shape}, expected {want}")


def _ovr(dec: np.ndarray, n_classes: int) -> np.ndarray:
    """libsvm's one-vs-one decisions to one-vs-rest scores (scikit-learn's
    ``_ovr_decision_function(dec < 0, -dec, n)``)."""
    votes = np.zeros((dec.shape[0], n_classes))
    conf = np.zeros((dec.shape[0], n_classes))
    k = 0
    for i in range(n_classes):
        for j in range(i + 1, n_classes):
            conf[:, i] += dec[:, k]
            conf[:, j] -= dec[:, k]
            votes[dec[:, k] >= 0, i] += 1  # dec < 0 is a vote for j
            votes[dec[:, k] < 0, j] += 1
            k += 1
    return votes + conf / (3 * (np.abs(conf) + 1))


class SvmClassifier:
    """PCA (whitened) -> max-abs scaling -> RBF SVM -> Platt probabilities, and the novelty
    gate (module docstring).  ``classes_`` are the labels, in the probability columns' order."""

    ARRAYS = ("pca_mean", "pca_components", "pca_scale", "scale", "support_vectors", "n_support", "dual_coef",
              "intercept", "gamma", "platt_a", "platt_b", "gate_mean", "gate_precision", "gate_limit")

    def __init__(self, classes: list[str], arrays: dict[str, np.ndarray]):
        self.classes_ = np.asarray(list(classes), dtype=object)
        n = len(classes)
        if n < 2:
            raise ArraysError(f"{n} class(es): a classifier needs at least 2")
        a = {k: _need(arrays, k, nd) for k, nd in (("pca_mean", 1), ("pca_components", 2), ("pca_scale", 1),
                                                    ("scale", 1), ("support_vectors", 2), ("n_support", 1),
                                                    ("dual_coef", 2), ("intercept", 1), ("gamma", 0),
                                                    ("platt_a", 1), ("platt_b", 1), ("gate_mean", 2),
                                                    ("gate_precision", 3), ("gate_limit", 0))}
        n_comp, n_feat = a["pca_components"].shape
        _shape("pca_mean", a["pca_mean"], (n_feat,))
        _shape("pca_scale", a["pca_scale"], (n_comp,))
        _shape("scale", a["scale"], (n_comp,))
        n_sv = a["support_vectors"].shape[0]
        _shape("support_vectors", a["support_vectors"], (n_sv, n_comp))
        _shape("n_support", a["n_support"], (n,))
        ns = a["n_support"]
        if (ns < 0).any() or (ns != np.round(ns)).any() or int(ns.sum()) != n_sv:
            raise ArraysError(f"array 'n_support': {ns.tolist()} does not add up to the {n_sv} support vectors")
        _shape("dual_coef", a["dual_coef"], (n - 1, n_sv))
        _shape("intercept", a["intercept"], (n * (n - 1) // 2,))
        for k in ("platt_a", "platt_b"):
            _shape(k, a[k], (n if n > 2 else 1,))
        _shape("gate_mean", a["gate_mean"], (n, n_comp))
        _shape("gate_precision", a["gate_precision"], (n, n_comp, n_comp))
        if (a["pca_scale"] <= 0).any() or (a["scale"] <= 0).any() or a["gamma"] <= 0 or a["gate_limit"] <= 0:
            raise ArraysError("a scale, gamma or the gate limit is not positive")
        self.a = a
        self.starts = np.r_[0, np.cumsum(ns.astype(int))]

    @property
    def n_features(self) -> int:
        return self.a["pca_components"].shape[1]

    def arrays(self) -> dict[str, np.ndarray]:
        return {k: np.asarray(v, np.float64) for k, v in self.a.items()}

    def _whitened(self, X: np.ndarray) -> np.ndarray:
        a = self.a
        return ((np.asarray(X, np.float64) - a["pca_mean"]) @ a["pca_components"].T) / a["pca_scale"]

    def _scores(self, S: np.ndarray) -> np.ndarray:
        """The SVM's one-vs-rest scores (binary: one column, the decision for class 1)."""
        a, n = self.a, len(self.classes_)
        sv = a["support_vectors"]
        d2 = (S * S).sum(1)[:, None] - 2 * S @ sv.T + (sv * sv).sum(1)[None, :]
        K = np.exp(-a["gamma"] * np.maximum(d2, 0.0))
        dec = np.empty((S.shape[0], n * (n - 1) // 2))
        st, coef, p = self.starts, a["dual_coef"], 0
        for i in range(n):
            for j in range(i + 1, n):
                si, sj = slice(st[i], st[i + 1]), slice(st[j], st[j + 1])
                dec[:, p] = K[:, si] @ coef[j - 1, si] + K[:, sj] @ coef[i, sj] + a["intercept"][p]
                p += 1
        return -dec if n == 2 else _ovr(dec, n)

    def predict_proba(self, X: np.ndarray) -> np.ndarray:
        a, n = self.a, len(self.classes_)
        f = self._scores(self._whitened(X) / a["scale"])
        p = 1.0 / (1.0 + np.exp(a["platt_a"] * f + a["platt_b"]))
        if n == 2:
            proba = np.column_stack([1.0 - p[:, 0], p[:, 0]])
        else:
            den = p.sum(1, keepdims=True)
            proba = np.divide(p, den, out=np.full_like(p, 1.0 / n), where=den != 0)
        proba[(proba > 1.0) & (proba <= 1.0 + 1e-5)] = 1.0
        return proba

    def novelty(self, X: np.ndarray) -> np.ndarray:
        """Smallest squared Mahalanobis distance to a class, over the gate's limit (> 1: novel)."""
        T = self._whitened(X) / self.a["scale"]
        d2 = [np.einsum("ij,jk,ik->i", T - mu, P, T - mu) for mu, P in zip(self.a["gate_mean"], self.a["gate_precision"])]
        return np.min(d2, axis=0) / self.a["gate_limit"]

    @classmethod
    def from_sklearn(cls, gated) -> "SvmClassifier":
        """From a fitted ``terrain.classifier.GatedClassifier`` (PCA, MaxAbsScaler and a
        ``CalibratedClassifierCV(SVC(kernel="rbf"), method="sigmoid", ensemble=False)``)."""
        pipe = gated.pipeline
        pca, scaler, cal = pipe.named_steps["pca"], pipe.named_steps["scale"], pipe.named_steps["svm"]
        if len(cal.calibrated_classifiers_) != 1:
            raise ArraysError("only a calibration with ensemble=False (one SVM) can be exported")
        cc = cal.calibrated_classifiers_[0]
        svc = cc.estimator
        if svc.kernel != "rbf" or list(svc.classes_) != list(cal.classes_):
            raise ArraysError("only an RBF SVM over all the classes can be exported")
        scale = np.sqrt(pca.explained_variance_) if pca.whiten else np.ones(pca.n_components_)
        scale = np.maximum(scale, np.finfo(np.float64).eps)
        arrays = {
            "pca_mean": pca.mean_, "pca_components": pca.components_, "pca_scale": scale,
            "scale": scaler.scale_, "support_vectors": svc.support_vectors_, "n_support": svc._n_support,
            "dual_coef": svc._dual_coef_, "intercept": svc._intercept_, "gamma": np.float64(svc._gamma),
            "platt_a": np.array([c.a_ for c in cc.calibrators], float),
            "platt_b": np.array([c.b_ for c in cc.calibrators], float),
            # the gate's Gaussians live where the SVM's input does (after PCA and scaling)
            "gate_mean": np.array([mu for mu, _ in gated.gate_]),
            "gate_precision": np.array([P for _, P in gated.gate_]),
            "gate_limit": np.float64(gated.limit_ if np.isfinite(gated.limit_) else np.finfo(np.float64).max)}
        return cls([str(c) for c in cal.classes_], arrays)


class MlpRegressor:
    """A standardised ReLU network with a linear output (module docstring)."""

    def __init__(self, arrays: dict[str, np.ndarray]):
        a = {k: _need(arrays, k, 1) for k in ("x_mean", "x_scale", "y_mean", "y_scale", "n_layers")}
        nl = a["n_layers"]
        if nl.shape != (1,) or not 1 <= nl[0] <= 16 or nl[0] != round(nl[0]):
            raise ArraysError("array 'n_layers': expected one whole number 1-16")
        n_in = a["x_mean"].shape[0]
        _shape("x_scale", a["x_scale"], (n_in,))
        for k in ("y_mean", "y_scale"):
            _shape(k, a[k], (1,))
        width = n_in
        for i in range(int(nl[0])):
            W, b = _need(arrays, f"W{i}", 2), _need(arrays, f"b{i}", 1)
            if W.shape[0] != width:
                raise ArraysError(f"array 'W{i}': shape {W.shape}, expected ({width}, ...)")
            _shape(f"b{i}", b, (W.shape[1],))
            a[f"W{i}"], a[f"b{i}"] = W, b
            width = W.shape[1]
        if width != 1:
            raise ArraysError(f"the network ends in {width} outputs, expected 1")
        if (a["x_scale"] <= 0).any() or a["y_scale"][0] <= 0:
            raise ArraysError("a standardisation scale is not positive")
        self.a, self.n_layers = a, int(nl[0])

    @property
    def n_features(self) -> int:
        return self.a["x_mean"].shape[0]

    def arrays(self) -> dict[str, np.ndarray]:
        return dict(self.a)

    def predict(self, X: np.ndarray) -> np.ndarray:
        a = self.a
        h = (np.asarray(X, np.float64) - a["x_mean"]) / a["x_scale"]
        for i in range(self.n_layers):
            h = h @ a[f"W{i}"] + a[f"b{i}"]
            if i < self.n_layers - 1:
                h = np.maximum(h, 0.0)
        return h[:, 0] * a["y_scale"][0] + a["y_mean"][0]

    @classmethod
    def from_sklearn(cls, net) -> "MlpRegressor":
        """From a fitted ``TransformedTargetRegressor(Pipeline(StandardScaler, MLPRegressor(relu)),
        transformer=StandardScaler)`` (``longitudinal.calibrate.fit_network``)."""
        xs, mlp = net.regressor_.steps[0][1], net.regressor_.steps[-1][1]
        ys = net.transformer_
        if mlp.activation != "relu" or mlp.out_activation_ != "identity":
            raise ArraysError(f"only a ReLU network with a linear output can be exported (this: {mlp.activation})")
        arrays = {"x_mean": xs.mean_, "x_scale": xs.scale_, "y_mean": np.atleast_1d(ys.mean_),
                  "y_scale": np.atleast_1d(ys.scale_), "n_layers": np.array([len(mlp.coefs_)], float)}
        for i, (W, b) in enumerate(zip(mlp.coefs_, mlp.intercepts_)):
            arrays[f"W{i}"], arrays[f"b{i}"] = W, b
        return cls(arrays)
