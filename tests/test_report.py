"""report.md's train/test gap flag and the learning-curve figure, from run folders on disk."""

import pandas as pd

from coordbench.figures import learning_curves
from coordbench.report import _generalisation
from coordbench.results import write_run


def _fake_run(out, controller, seed, train_kh, test_kh, training=None):
    path = out / "runs" / controller / f"seed_{seed}"
    metrics = {p: {"discomfort_kh": kh} for p, kh in (("train", train_kh), ("test", test_kh))}
    tmp = out / f"training-{controller}-{seed}"
    if training is not None:
        tmp.mkdir(parents=True)
        pd.DataFrame(training).to_csv(tmp / "training.csv", index=False)
    write_run(path, config={"run": {"controller": controller, "seed": seed}, "district": {"name": "d"}},
              traces=pd.DataFrame(), metrics=metrics, training_dir=tmp if training is not None else None)
    return path


def test_report_flags_runs_that_lose_comfort_on_the_test_period(tmp_path):
    _fake_run(tmp_path, "isac", 0, train_kh=40.0, test_kh=8000.0)
    _fake_run(tmp_path, "isac", 1, train_kh=40.0, test_kh=70.0)  # 1.75x: not flagged
    _fake_run(tmp_path, "rbc", 0, train_kh=0.2, test_kh=0.9)  # under 1 K.h per house: not worth a flag
    lines = _generalisation(tmp_path, "d", ["isac", "rbc"])
    flagged = [line for line in lines if line.startswith("- ")]
    assert flagged == ["- **isac seed 0**: test discomfort 8000.0 K.h per house, 200.0x its train 40.0 K.h"]


def test_learning_curves_from_training_records(tmp_path):
    assert learning_curves(tmp_path, "d", ["rbc"], tmp_path) is None  # no learner: no figure
    rows = [{"episode": e, "return": -100.0 + e, "jan_exceedance_pct": (50.0 - e) if e % 2 else None}
            for e in range(4)]
    for seed in (0, 1):
        _fake_run(tmp_path, "isac", seed, 1.0, 1.0, training=rows)
    path = learning_curves(tmp_path, "d", ["isac", "rbc"], tmp_path)
    assert path.name == "learning_curves.png" and path.stat().st_size > 10_000
