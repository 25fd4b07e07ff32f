"""Input coverage: did a learned policy meet, on the test period, inputs it never saw in training?

A policy sees at test only what it saw vary in training: a feature constant in training
(vermont25's reference r_k: 125 kWh all January, 87 kWh all February) or one far outside its
training spread reaches weights that learned nothing about it. For every observation feature
of the building agents this compares the frozen test episode's values with the train period's:
standard scores on the policy's own normaliser when it has one (`Controller.input_normalizer`),
else on the frozen train episode's per-house mean and std, and the share of test hours outside
each house's train range: the frozen train episode's, widened by the range of the inputs
training fed the policy when its normaliser records one (a randomised training, e.g.
`reference_spread`, shows the policy values the frozen episode does not). A feature the policy
does not read (gain 0) is reported but never flagged.
"""

from __future__ import annotations

import numpy as np

Z_LIMIT = 5.0  # |z| beyond this on the test period is outside what training covered (the normaliser's clip)
OUTSIDE_LIMIT_PCT = 25.0  # a house whose test values leave its train range in more hours than this is flagged


def coverage(train: np.ndarray, test: np.ndarray, names: list[str], normalizer=None) -> dict:
    """train, test: (K, N, O) observations of the N building agents, hour by hour; `normalizer`:
    (loc, scale, gain[, lo, hi]) arrays (N, O) of the policy, or None; lo, hi: the range of the
    inputs its training used (NaN where unknown). Returns, per feature name: whether the
    policy reads it, whether it was constant in a house's training (gain 0 in the normaliser, else
    constant over the frozen train episode), the largest |z| on each period
    and the share of test hours outside a house's train range (worst house and district mean, %)."""
    train, test = np.asarray(train, dtype=float), np.asarray(test, dtype=float)
    if train.ndim != 3 or test.shape[1:] != train.shape[1:] or train.shape[2] != len(names):
        raise ValueError(f"observations {train.shape} (train) and {test.shape} (test) do not fit {len(names)} features")
    lo, hi = train.min(0), train.max(0)  # (N, O)
    if normalizer is None:
        constant = hi - lo <= 1e-6 * np.maximum(np.abs(lo), 1.0)
        loc, std = train.mean(0), train.std(0)
        scale, gain = np.where(constant, 1.0, std), (~constant).astype(float)
        read = np.ones_like(constant)
        basis = "train episode"
    else:  # what the policy saw vary is what its normaliser was fitted on (the frozen episode may hold still)
        loc, scale, gain, *seen = (np.asarray(v, dtype=float) for v in normalizer)
        read, constant = gain > 0, gain == 0
        basis = "policy normaliser"
        if seen:  # fmin/fmax: an unknown (NaN) range leaves the episode's
            lo, hi = np.fmin(lo, seen[0]), np.fmax(hi, seen[1])
    tol = 1e-6 * np.maximum(np.abs(lo), 1.0)
    outside = ((test < lo - tol) | (test > hi + tol)).mean(0) * 100  # (N, O)

    def max_z(x):
        return np.abs((x - loc) / scale * gain).max(0)  # (N, O)

    z_train, z_test = max_z(train), max_z(test)
    features = {}
    for j, name in enumerate(names):
        features[name] = {
            "read": bool(read[:, j].any()),
            "constant_in_train": bool(constant[:, j].any()),
            "max_abs_z_train": round(float(z_train[:, j].max()), 3),
            "max_abs_z_test": round(float(z_test[:, j].max()), 3),
            "outside_train_range_pct_worst": round(float(outside[:, j].max()), 2),
            "outside_train_range_pct_mean": round(float(outside[:, j].mean()), 2),
            "worst_house": int(outside[:, j].argmax()),
        }
    return {"z_basis": basis, "features": features}


def flags(cov: dict) -> list[str]:
    """One line per feature the policy reads and met outside its training: constant in a house's
    training but different at test, |z| beyond Z_LIMIT and beyond the train episode's largest, or
    a house outside its range in more than OUTSIDE_LIMIT_PCT of the test hours."""
    out = []
    for name, f in cov["features"].items():
        if not f["read"]:
            continue
        why = []
        if f["constant_in_train"] and f["outside_train_range_pct_worst"] > 0:
            why.append(f"constant in training, different at test in {f['outside_train_range_pct_worst']:.0f} % "
                       "of a house's hours")
        if f["max_abs_z_test"] > max(Z_LIMIT, f["max_abs_z_train"]):  # beyond the clip, and beyond January's
            why.append(f"|z| up to {f['max_abs_z_test']:.1f} at test (train {f['max_abs_z_train']:.1f}; "
                       f"{cov['z_basis']})")
        if f["outside_train_range_pct_worst"] > OUTSIDE_LIMIT_PCT and not f["constant_in_train"]:
            why.append(f"outside its train range in {f['outside_train_range_pct_worst']:.0f} % of the test hours "
                       f"of B{f['worst_house']}")
        if why:
            out.append(f"{name}: " + "; ".join(why))
    return out
