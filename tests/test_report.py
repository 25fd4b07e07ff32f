"""report.md's train/test gap flag and the learning-curve figure, from run folders on disk."""

import pandas as pd

from coordbench.figures import learning_curves, learning_data
from coordbench.report import _generalisation
from coordbench.results import write_run


_RECORD = {"budget": {"name": "smoke"}, "code_version": "test"}  # what the report's provenance reads


def _fake_run(out, controller, seed, train_kh, test_kh, training=None, houses=None, train_exceedance=None):
    """`houses`: per-house K.h, {"train": [...], "test": [...]}, whose means are the run's."""
    path = out / "runs" / controller / f"seed_{seed}"
    metrics = {p: {"nmbe": 0.0, "cvrmse": 0.0, "exceedance_pct": 0.0, "discomfort_kh": kh, "sv_med_kwh": 0.0}
               for p, kh in (("train", train_kh), ("test", test_kh))}  # what a table reads, finite
    if train_exceedance is not None:
        metrics["train"]["exceedance_pct"] = train_exceedance
    district = {"name": "d"}
    if houses is not None:
        for p in metrics:
            metrics[p]["per_building"] = {"discomfort_kh": houses[p]}
        district["buildings"] = [{"id": f"h{i}"} for i in range(len(houses["test"]))]
    tmp = out / f"training-{controller}-{seed}"
    if training is not None:
        tmp.mkdir(parents=True)
        pd.DataFrame(training).to_csv(tmp / "training.csv", index=False)
    write_run(path, config={"run": {"controller": controller, "seed": seed}, "district": district, **_RECORD},
              traces=pd.DataFrame(), metrics=metrics, training_dir=tmp if training is not None else None)
    return path


def test_report_flags_runs_that_lose_comfort_on_the_test_period(tmp_path):
    _fake_run(tmp_path, "isac", 0, train_kh=40.0, test_kh=8000.0)
    _fake_run(tmp_path, "isac", 1, train_kh=40.0, test_kh=70.0)  # 1.75x: not flagged
    _fake_run(tmp_path, "rbc", 0, train_kh=0.2, test_kh=0.9)  # under 1 K.h per house: not worth a flag
    lines = _generalisation(tmp_path, "d", ["isac", "rbc"])
    flagged = [line for line in lines if line.startswith("- ")]
    assert flagged == ["- **isac seed 0**: test discomfort 8000.0 K.h per house, 200.0x its train 40.0 K.h"]


def test_report_names_the_houses_that_carry_a_gap(tmp_path):
    # One house overheats in February (mean 2000 = (30 + 30 + 30 + 7910) / 4): without it the
    # rest are at 30 K.h, under 2x their train 40. A gap of the same size in every house is spread.
    _fake_run(tmp_path, "mappo", 0, train_kh=40.0, test_kh=2000.0,
              houses={"train": [40.0] * 4, "test": [30.0, 30.0, 30.0, 7910.0]})
    _fake_run(tmp_path, "mappo", 1, train_kh=40.0, test_kh=200.0, houses={"train": [40.0] * 4, "test": [200.0] * 4})
    flagged = [line for line in _generalisation(tmp_path, "d", ["mappo"]) if line.startswith("- ")]
    assert flagged == [
        "- **mappo seed 0**: test discomfort 2000.0 K.h per house, 50.0x its train 40.0 K.h; carried by "
        "B3 (h3: 7910.0 vs 40.0): without it, 30.0 K.h vs train 40.0",
        "- **mappo seed 1**: test discomfort 200.0 K.h per house, 5.0x its train 40.0 K.h; spread over the houses"]


def test_learning_curves_from_training_records(tmp_path):
    import numpy as np

    assert learning_curves(tmp_path, "d", ["rbc"], tmp_path) is None  # no learner: no figure
    for seed in (0, 1):
        rows = [{"episode": e, "return": -100.0 + e + 10 * seed, "jan_exceedance_pct": (50.0 - e) if e % 2 else None}
                for e in range(4)]
        if seed == 1:  # only the later run logs the policy's entropy (an older code version did not)
            for e, row in enumerate(rows):
                row["entropy"] = np.nan if e == 0 else -0.1 * e  # no update in the warm-up episode
        _fake_run(tmp_path, "isac", seed, 1.0, 1.0, training=rows)
    curves = learning_data(tmp_path, "d", ["isac", "rbc"])
    assert list(curves) == ["isac"]
    c = curves["isac"]
    assert c["seeds"] == 2 and list(c["episodes"]) == [1, 2, 3, 4]
    mean, lo, hi = c["return"]
    assert list(mean) == [-95.0, -94.0, -93.0, -92.0] and list(lo) == [-100.0, -99.0, -98.0, -97.0]
    # Evaluations after episodes 2 and 4 (0-based 1 and 3): 49 and 47 %; the last one is episode 4's.
    assert list(c["evals"][0]) == [2, 4] and list(c["evals"][1]) == [49.0, 47.0]
    entropy, logged = c["entropy"]
    assert logged == 1 and np.isnan(entropy[0]) and np.allclose(entropy[1:], [-0.1, -0.2, -0.3])
    path = learning_curves(tmp_path, "d", ["isac", "rbc"], tmp_path)
    assert path.name == "learning_curves.png" and path.stat().st_size > 10_000


def test_learning_data_ends_on_the_frozen_train_score_when_no_evaluation_closes_the_run(tmp_path):
    rows = [{"episode": e, "return": -10.0 * e} for e in range(3)]
    _fake_run(tmp_path, "mappo", 0, 1.0, 1.0, training=rows, train_exceedance=12.5)
    c = learning_data(tmp_path, "d", ["mappo"])["mappo"]
    assert list(c["evals"][0]) == [3] and list(c["evals"][1]) == [12.5] and c["entropy"] is None


def test_table_gives_sample_std_and_a_bootstrap_interval_from_three_seeds(tmp_path):
    import numpy as np

    from coordbench.leaderboard import COLUMNS, build_table, to_json, to_markdown

    values = {0: 10.0, 1: 12.0, 2: 17.0}
    for seed, v in values.items():
        path = tmp_path / "runs" / "isac" / f"seed_{seed}"
        metrics = {p: {key: v for _, q, key, _ in COLUMNS if q == p} for p in ("train", "test")}
        write_run(path, config={"run": {"controller": "isac", "seed": seed, "budget": "smoke"},
                                "district": {"name": "d"}, **_RECORD}, traces=pd.DataFrame(), metrics=metrics)
    row = build_table(tmp_path, "d", budget="smoke", seeds=3).iloc[0]
    assert row.test_cvrmse_mean == 13.0
    assert row.test_cvrmse_std == np.std([10.0, 12.0, 17.0], ddof=1)  # sample std: 3.61, not 2.94
    assert 10.0 <= row.test_cvrmse_ci_lo < 13.0 < row.test_cvrmse_ci_hi <= 17.0
    md = to_markdown(build_table(tmp_path, "d", budget="smoke", seeds=3), "d")
    assert f"13.00 ± 3.61 [{row.test_cvrmse_ci_lo:.2f}, {row.test_cvrmse_ci_hi:.2f}]" in md
    one = build_table(tmp_path, "d", budget="smoke", seeds=2).iloc[0]  # two seeds: a std, no interval
    assert one.seeds == 2 and pd.isna(one.test_cvrmse_ci_lo)
    import json

    saved = json.loads(to_json(build_table(tmp_path, "d", budget="smoke", seeds=2), "d"))
    assert saved["rows"][0]["test_cvrmse"]["ci95"] is None and saved["rows"][0]["test_cvrmse"]["std"] > 0
