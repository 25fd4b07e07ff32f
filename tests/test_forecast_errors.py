"""Seeded forecast errors on the MPCs' forecasts (mpc/forecast.py `ForecastErrors`): their
statistics, nothing at sigma 0, and a run that they change and `evaluate` reproduces."""

import json

import numpy as np
import pandas as pd
import pytest

from coordbench import registry
from coordbench.mpc.forecast import ForecastErrors, NoisyForecaster, PerfectForecaster
from coordbench.runner import RunConfig, evaluate, run


def test_error_paths_grow_with_the_lead_as_documented():
    fe = ForecastErrors(load_sigma=0.2, pv_sigma=0.1, t_out_sigma_k=2.0, rho=0.9)
    rng = np.random.default_rng(0)
    paths = np.stack([fe.paths(rng, 12) for _ in range(20000)])  # (draws, 3, H)
    lead = np.arange(1, 13)
    expected = np.array([0.2, 0.1, 2.0])[:, None] * np.sqrt(1 - 0.9 ** (2 * lead))
    assert np.allclose(paths.std(axis=0), expected, rtol=0.03)
    assert np.allclose(paths.mean(axis=0), 0.0, atol=0.03 * expected.max())
    # neighbouring leads err together: corr(e_1, e_2) = rho sigma_1 / sigma_2
    c = np.corrcoef(paths[:, 0, 0], paths[:, 0, 1])[0, 1]
    assert np.isclose(c, 0.9 * expected[0, 0] / expected[0, 1], atol=0.02)


@pytest.mark.parametrize("bad, match", [({"load_sigma": -0.1}, r"load_sigma must be a number in \[0, 1\]"),
                                        ({"rho": 1.0}, "rho must be"), ({"seed": 1.5}, "seed must be"),
                                        ({"load_sgma": 0.1}, "forecast_errors has no key.*load_sgma")])
def test_bad_forecast_errors_are_refused_in_one_line(bad, match):
    with pytest.raises(ValueError, match=match):
        registry.get("mpc").make_config({"forecast_errors": bad})


def test_forecasters_the_options_make(data_dir):
    from coordbench.envs.parallel_env import DistrictParallelEnv

    env = DistrictParallelEnv(district="vermont3", period="test", central_agent=True, data_dir=data_dir,
                              hvac_action="power", run_seed=5)
    cfg = registry.get("battery_mpc").make_config
    assert type(cfg().make_forecaster(env)) is PerfectForecaster
    assert type(cfg({"forecast_errors": {"load_sigma": 0.0, "seed": 3}}).make_forecaster(env)) is PerfectForecaster
    noisy = cfg({"forecast_errors": {"load_sigma": 0.1, "t_out_sigma_k": 1.0}}).make_forecaster(env)
    perfect = PerfectForecaster(env)
    a, b = noisy.forecast(3, 12), perfect.forecast(3, 12)
    assert isinstance(noisy, NoisyForecaster) and np.array_equal(a.reference_kwh, b.reference_kwh)
    assert not np.allclose(a.other_load_kwh, b.other_load_kwh) and not np.allclose(a.t_out_c, b.t_out_c)
    again = cfg({"forecast_errors": {"load_sigma": 0.1, "t_out_sigma_k": 1.0}}).make_forecaster(env).forecast(3, 12)
    assert np.array_equal(a.other_load_kwh, again.other_load_kwh)  # seeded by (run seed, period, hour)
    env.run_seed = 6
    other = cfg({"forecast_errors": {"load_sigma": 0.1}}).make_forecaster(env).forecast(3, 12)
    assert not np.allclose(other.other_load_kwh, a.other_load_kwh)
    t_only = cfg({"forecast_errors": {"t_out_sigma_k": 1.0}}).make_forecaster(env).forecast(3, 12)
    assert np.array_equal(t_only.other_load_kwh, b.other_load_kwh) and not np.allclose(t_only.t_out_c, b.t_out_c)
    # PV's error is on PV alone: with no PV in an hour, a PV-only error changes nothing then
    pv_only = cfg({"forecast_errors": {"pv_sigma": 0.5}}).make_forecaster(env).forecast(0, 12)
    night = env.baseline.traces["pv_kwh"].sum(axis=1)[:12] == 0
    exact = perfect.forecast(0, 12).other_load_kwh
    assert night.any() and (~night).any()
    assert np.allclose(pv_only.other_load_kwh[night], exact[night])
    assert not np.allclose(pv_only.other_load_kwh[~night], exact[~night])


def test_errors_change_the_battery_mpc_and_evaluate_reproduces_them(tmp_path, data_dir):
    zero = {"forecast_errors": {"load_sigma": 0.0, "t_out_sigma_k": 0.0}}
    noisy = {"forecast_errors": {"load_sigma": 0.3}}
    for name, options in (("perfect", {}), ("zero", zero), ("noisy", noisy)):
        run(RunConfig(controller="battery_mpc", district="vermont3", options=options), tmp_path / name,
            data_dir=data_dir)
    perfect = (tmp_path / "perfect" / "traces.csv").read_bytes()
    assert (tmp_path / "zero" / "traces.csv").read_bytes() == perfect  # sigma 0: bit for bit today's
    a, b = (pd.read_csv(tmp_path / n / "traces.csv") for n in ("perfect", "noisy"))
    assert (a["battery_kwh"] - b["battery_kwh"]).abs().max() > 0.1  # the batteries answer the wrong forecasts
    metrics = json.loads((tmp_path / "noisy" / "metrics.json").read_text())
    summary = metrics["test"]["controller"]["forecast_errors"]
    assert 0 < summary["other_load_rmse_lead1_pct"] < summary["other_load_rmse_leadH_pct"]
    assert "forecast_errors" not in json.loads((tmp_path / "perfect" / "metrics.json").read_text())["test"]["controller"]
    again = evaluate(tmp_path / "noisy", data_dir=data_dir)
    assert again["nmbe"] == pytest.approx(metrics["test"]["nmbe"], rel=1e-9)
