"""Fit the ``gt-noisy`` stand-in detector to what the premise measurement says a real detector does.

Input: the per-view table of :mod:`lookaround_cli.evaluation.view_agreement` (each ground-truth view
of an object: its viewing factors, whether a detection matched it, the detection's class and
probability row). Output: a :class:`~lookaround_cli.mapping.noise.FactorNoiseModel`:

- detection: a logistic regression of "detected" on one-hot bins of distance, angle to the front,
  truncation and occlusion (L2-regularised, Newton steps); unknown factors add nothing;
- class: the same regression of "right class" on the detected views, plus a per-object random
  logit offset whose spread ``object_sigma`` is chosen (grid search, Monte Carlo) so that the
  simulated per-object median view agreement and modal-class-right share match the measured ones,
  the intercept re-solved for each spread so that the view accuracy stays the measured one;
- a per-object random logit offset of detection (``object_sigma_detect``), chosen the same way so
  that the simulated share of objects never detected matches the measured one;
- the share of wrong views that name the object's most frequent wrong class (``confuser_share``)
  and the ranges of the predicted class's probability in right and wrong views.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from lookaround_cli.mapping.noise import NOISE_FACTORS, FactorNoiseModel


def _design(views: Any, bins: dict[str, tuple[float, ...]]) -> tuple[np.ndarray, list[tuple[str, int]]]:
    """(V, F) one-hot bin indicators of the factors and the (factor, bin) of each column."""
    cols, names = [], []
    for f in NOISE_FACTORS:
        if f not in bins or f not in views.factors:
            continue
        x = np.asarray(views.factors[f], np.float64)
        edges = np.asarray(bins[f], np.float64)
        k = np.searchsorted(edges, np.nan_to_num(x, nan=-np.inf), side="right") - 1
        for b in range(len(edges) - 1):
            cols.append(np.isfinite(x) & (k == b))
            names.append((f, b))
    X = np.stack(cols, 1).astype(np.float64) if cols else np.zeros((len(views), 0))
    return X, names


def logistic_fit(X: np.ndarray, y: np.ndarray, l2: float = 1.0, iters: int = 50) -> tuple[float, np.ndarray]:
    """L2-regularised logistic regression (unpenalised intercept) by Newton's method.

    Args:
        X: (N, F) features.
        y: (N,) 0/1 targets.
        l2: penalty on the coefficients (not the intercept).
        iters: Newton steps.

    Returns:
        intercept and (F,) coefficients.
    """
    n, F = X.shape
    A = np.concatenate([np.ones((n, 1)), X], 1)
    w = np.zeros(F + 1)
    p0 = float(np.clip(y.mean() if n else 0.5, 1e-3, 1 - 1e-3))
    w[0] = math.log(p0 / (1 - p0))
    reg = np.full(F + 1, float(l2))
    reg[0] = 0.0
    for _ in range(iters):
        p = 1.0 / (1.0 + np.exp(-(A @ w)))
        g = A.T @ (p - y) + reg * w
        H = (A * (p * (1 - p))[:, None]).T @ A + np.diag(reg) + 1e-9 * np.eye(F + 1)
        step = np.linalg.solve(H, g)
        w -= step
        if np.abs(step).max() < 1e-8:
            break
    return float(w[0]), w[1:]


def _tables(names: list[tuple[str, int]], coef: np.ndarray, bins: dict[str, tuple[float, ...]]) -> dict[str, tuple[float, ...]]:
    out = {f: [0.0] * (len(e) - 1) for f, e in bins.items() if any(n[0] == f for n in names)}
    for (f, b), c in zip(names, coef):
        out[f][b] = round(float(c), 4)
    return {f: tuple(v) for f, v in out.items()}


def _object_index(object_id: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    ids, inv = np.unique(object_id, return_inverse=True)
    return ids, inv


def simulate_object_stats(eta: np.ndarray, obj: np.ndarray, ref: np.ndarray, confuser: np.ndarray, sigma: float,
                          confuser_share: float, num_classes: int, reps: int, rng: np.random.Generator) -> tuple[float, float, float]:
    """Monte Carlo (median view agreement, modal-class-right share, view accuracy) of detected views.

    Args:
        eta: (D,) logit of "right class" per detected view (before the object effect).
        obj: (D,) object row of each view (0..U-1).
        ref: (U,) true class per object.
        confuser: (U,) confuser class per object.
        sigma: spread of the per-object logit offset.
        confuser_share: share of wrong views naming the confuser.
        num_classes: K.
        reps: replicates.
        rng: random generator.
    """
    U = len(ref)
    med, modal, acc = [], [], []
    for _ in range(reps):
        z = rng.normal(0.0, sigma, U) if sigma > 0 else np.zeros(U)
        p = 1.0 / (1.0 + np.exp(-(eta + z[obj])))
        right = rng.random(len(eta)) < p
        rand = rng.integers(1, num_classes, len(eta))  # another class: shift past the true one
        other = np.where(rand >= ref[obj], rand + 1, rand)
        pred = np.where(right, ref[obj], np.where(rng.random(len(eta)) < confuser_share, confuser[obj], other))
        counts = np.zeros((U, num_classes + 1))
        np.add.at(counts, (obj, pred), 1)
        n = counts.sum(1)
        has = n > 0
        modal_c = counts.argmax(1)
        med.append(float(np.median(counts.max(1)[has] / n[has])) if has.any() else float("nan"))
        modal.append(float((modal_c[has] == ref[has]).mean()) if has.any() else float("nan"))
        acc.append(float(right.mean()) if len(right) else float("nan"))
    return float(np.nanmean(med)), float(np.nanmean(modal)), float(np.nanmean(acc))


def fit_factor_noise(views: Any, num_classes: int, bins: dict[str, tuple[float, ...]], min_object_views: int = 3,
                     sigmas: tuple[float, ...] = (0.0, 0.5, 1.0, 1.5, 2.0, 2.5, 3.0, 4.0), reps: int = 20, seed: int = 0,
                     source: str = "") -> tuple[FactorNoiseModel, dict[str, Any]]:
    """Fit a :class:`FactorNoiseModel` to a measured view table.

    Args:
        views: :class:`~lookaround_cli.evaluation.view_agreement.Views` of a detector on frames with
            ground truth (``ref_class`` = the true class).
        num_classes: K.
        bins: factor -> bin edges (those of the measurement).
        min_object_views: objects with fewer views are left out (as the measurement does).
        sigmas: candidate spreads of the per-object difficulty.
        reps: Monte Carlo replicates per candidate.
        seed: random seed of the simulation.
        source: description recorded in the model.

    Returns:
        The model and a report of the fit (targets, the simulated figures per candidate spread).
    """
    ids, inv = _object_index(views.object_id)
    nviews = np.bincount(inv, minlength=len(ids))
    keep = nviews[inv] >= min_object_views
    sub_obj = inv[keep]
    X, names = _design(views, bins)
    X = X[keep]
    pred = views.pred_class[keep]
    ref_view = views.ref_class[keep]
    det = pred > 0
    b0, cd = logistic_fit(X, det.astype(np.float64))
    right = (pred == ref_view)[det]
    a0, ca = logistic_fit(X[det], right.astype(np.float64))
    # objects with detections, their true class, and their most frequent wrong class
    u_ids, u_inv = np.unique(sub_obj[det], return_inverse=True)
    U = len(u_ids)
    ref_obj = np.zeros(U, np.int64)
    ref_obj[u_inv] = ref_view[det]
    wrong_counts = np.zeros((U, num_classes + 1))
    np.add.at(wrong_counts, (u_inv[~right], pred[det][~right]), 1)
    confuser = np.where(wrong_counts.sum(1) > 0, wrong_counts.argmax(1), (ref_obj % num_classes) + 1)
    n_wrong = int((~right).sum())
    confuser_share = float((pred[det][~right] == confuser[u_inv[~right]]).mean()) if n_wrong else 1.0
    # measured per-object figures over the detected views
    counts = np.zeros((U, num_classes + 1))
    np.add.at(counts, (u_inv, pred[det]), 1)
    target_med = float(np.median(counts.max(1) / counts.sum(1))) if U else float("nan")
    target_modal = float((counts.argmax(1) == ref_obj).mean()) if U else float("nan")
    target_acc = float(right.mean()) if len(right) else float("nan")
    eta0 = a0 + X[det] @ ca
    rng = np.random.default_rng(seed)
    trials, best = [], None
    for s in sigmas:
        lo, hi = -8.0, 8.0  # intercept shift keeping the simulated view accuracy at the measured one
        for _ in range(18):
            mid = (lo + hi) / 2
            z = np.random.default_rng([seed, 1]).normal(0.0, s, (reps, U)) if s > 0 else np.zeros((reps, U))
            acc = float((1.0 / (1.0 + np.exp(-(eta0[None, :] + mid + z[:, u_inv])))).mean())
            lo, hi = (mid, hi) if acc < target_acc else (lo, mid)
        shift = (lo + hi) / 2
        med, modal, acc = simulate_object_stats(eta0 + shift, u_inv, ref_obj, confuser, s, confuser_share, num_classes, reps, rng)
        loss = (med - target_med) ** 2 + (modal - target_modal) ** 2
        trials.append({"object_sigma": s, "intercept_shift": round(shift, 4), "agreement_median": round(med, 4),
                       "modal_correct_share": round(modal, 4), "view_accuracy": round(acc, 4), "loss": round(loss, 6)})
        if best is None or loss < best[0]:
            best = (loss, s, shift)
    assert best is not None
    _, sigma, shift = best
    # detection: the per-object offset that reproduces the share of never-detected objects
    n_obj = int(sub_obj.max()) + 1 if len(sub_obj) else 0
    target_never = float(np.mean(np.bincount(sub_obj, weights=det, minlength=n_obj)[np.unique(sub_obj)] == 0)) if n_obj else 0.0
    eta_d = b0 + X @ cd
    det_trials, best_d = [], None
    for s in sigmas:
        lo, hi = -8.0, 8.0
        zd = np.random.default_rng([seed, 2]).normal(0.0, s, (reps, n_obj)) if s > 0 else np.zeros((reps, n_obj))
        for _ in range(18):  # intercept shift keeping the view detection rate
            mid = (lo + hi) / 2
            rate = float((1.0 / (1.0 + np.exp(-(eta_d[None, :] + mid + zd[:, sub_obj])))).mean())
            lo, hi = (mid, hi) if rate < float(det.mean()) else (lo, mid)
        sh = (lo + hi) / 2
        p = 1.0 / (1.0 + np.exp(-(eta_d[None, :] + sh + zd[:, sub_obj])))
        got = rng.random(p.shape) < p
        never = float(np.mean([np.mean(np.bincount(sub_obj, weights=g, minlength=n_obj)[np.unique(sub_obj)] == 0) for g in got]))
        det_trials.append({"object_sigma_detect": s, "intercept_shift": round(sh, 4), "never_detected_share": round(never, 4)})
        if best_d is None or abs(never - target_never) < best_d[0]:
            best_d = (abs(never - target_never), s, sh)
    assert best_d is not None  # the grid above has at least one trial
    _, sigma_d, shift_d = best_d
    top = views.probs[keep][det][np.arange(int(det.sum())), pred[det]] if det.any() else np.zeros(0)

    def q(x: np.ndarray, default: tuple[float, float]) -> tuple[float, float]:
        return (round(float(np.quantile(x, 0.1)), 3), round(float(np.quantile(x, 0.9)), 3)) if len(x) >= 5 else default

    model = FactorNoiseModel(
        bins={f: tuple(float(x) for x in bins[f]) for f in bins},
        detect_logit=_tables(names, cd, bins), accuracy_logit=_tables(names, ca, bins),
        base_detect=round(float(1 / (1 + math.exp(-(b0 + shift_d)))), 5), base_accuracy=round(float(1 / (1 + math.exp(-(a0 + shift)))), 5),
        object_sigma=float(sigma), object_sigma_detect=float(sigma_d), confuser_share=round(confuser_share, 4),
        right_conf=q(top[right], (0.55, 0.95)), wrong_conf=q(top[~right], (0.5, 0.8)), source=source)
    report = {"views": int(keep.sum()), "detected_views": int(det.sum()), "objects": int(U),
              "targets": {"view_detection_rate": round(float(det.mean()), 4) if len(det) else None,
                          "view_accuracy": round(target_acc, 4), "agreement_median": round(target_med, 4),
                          "modal_correct_share_detected": round(target_modal, 4), "confuser_share": round(confuser_share, 4),
                          "never_detected_share": round(target_never, 4)},
              "object_sigma_trials": trials, "chosen_object_sigma": sigma,
              "object_sigma_detect_trials": det_trials, "chosen_object_sigma_detect": sigma_d}
    return model, report
