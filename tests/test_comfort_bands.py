"""A comfort band per house (the district YAML's `buildings[].comfort_band_c`): read, scored by
the metrics and the reward, kept by the RBC, the MPC and the setpoint meaning; one band for
every house is bit for bit the district band."""

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import yaml

from coordbench.envs.district import DistrictConfigError, load_district
from coordbench.metrics import band_bounds, discomfort_kh, exceedance_pct, violation_k
from coordbench.runner import RunConfig, run

COOL = [18.0, 21.0]  # house 0's occupants like it cooler than the district's [20, 24]


def _district(tmp_path, bands, name="vermont3_bands") -> Path:
    data = yaml.safe_load((Path(__file__).parents[1] / "envs" / "districts" / "vermont3.yaml").read_text())
    for b, band in zip(data["buildings"], bands):
        if band is not None:
            b["comfort_band_c"] = band
    data["name"] = name
    path = tmp_path / f"{name}.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def test_violation_per_house_by_hand():
    temps = np.array([[19.0, 19.0], [22.0, 25.0]])  # (K=2, N=2)
    bands = np.array([[18.0, 21.0], [20.0, 24.0]])
    assert np.allclose(violation_k(temps, bands), [[0.0, 1.0], [1.0, 1.0]])
    assert np.allclose(exceedance_pct(temps, bands), [50.0, 100.0])
    assert np.allclose(discomfort_kh(temps, bands), [1.0, 2.0])
    assert band_bounds((20.0, 24.0)) == (20.0, 24.0)


def test_bands_are_read_and_a_repeated_district_band_is_uniform(tmp_path):
    d = load_district(_district(tmp_path, [COOL, None, None]))
    assert not d.uniform_band and np.array_equal(d.house_bands, [COOL, [20, 24], [20, 24]])
    assert list(d.to_dict()["buildings"][0]["comfort_band_c"]) == COOL and "comfort_band_c" not in d.to_dict()["buildings"][1]
    same = load_district(_district(tmp_path, [[20, 24]] * 3, name="same"))
    assert same.uniform_band and same.house_bands == (20.0, 24.0)
    assert "comfort_band_c" not in load_district("vermont3").to_dict()["buildings"][0]
    with pytest.raises(DistrictConfigError, match=r"buildings\[0\].comfort_band_c must be \[low, high\]"):
        load_district(_district(tmp_path, [[24, 20], None, None], name="bad"))


@pytest.fixture(scope="module")
def band_runs(tmp_path_factory, data_dir):
    tmp = tmp_path_factory.mktemp("bands")
    cool, same = _district(tmp, [COOL, None, None]), _district(tmp, [[20.0, 24.0]] * 3, name="vermont3_same")
    out = {}
    for controller in ("rbc", "midpoint", "mpc"):
        for name, district in (("plain", "vermont3"), ("same", str(same)), ("cool", str(cool))):
            folder = tmp / f"{controller}_{name}"
            run(RunConfig(controller=controller, district=district), folder, data_dir=data_dir)
            out[controller, name] = folder
    return out


def _temps(folder, period="test") -> np.ndarray:
    t = pd.read_csv(folder / "traces.csv")
    t = t[t.period == period].sort_values(["step", "building"])
    return t["indoor_temp_c"].to_numpy().reshape(t.step.nunique(), -1)


@pytest.mark.parametrize("controller", ["rbc", "midpoint", "mpc"])
def test_one_band_written_per_house_is_bit_for_bit_the_district_band(band_runs, controller):
    plain, same = (band_runs[controller, n] for n in ("plain", "same"))
    assert (plain / "traces.csv").read_bytes() == (same / "traces.csv").read_bytes()


@pytest.mark.parametrize("controller", ["rbc", "midpoint", "mpc"])
def test_every_controller_keeps_the_cooler_house_cooler_and_the_metrics_score_its_band(band_runs, controller):
    plain, cool = (_temps(band_runs[controller, n]) for n in ("plain", "cool"))
    # house 0 is kept cooler (its band's middle is 19.5 degC, the district's 22): by the setpoint
    # meaning and the MPC by more than a kelvin; the RBC (a thermostat switching its levels where
    # the house leaves its band) over two days by less. The RBC acts per house, so the other houses
    # are as they were (houses do not interact thermally); in the setpoint meaning they hardly move
    # (the design-load calibration iterates until every house is on target, so theirs is refined
    # once more); under the MPC (one district problem tracking one reference) the others heat up
    # to 0.4 K more, taking up some of the load house 0 gave up
    cooler = plain[:, 0].mean() - cool[:, 0].mean()
    assert (0.2 if controller == "rbc" else 1.0) < cooler < 3.5
    tol = {"rbc": 1e-9, "midpoint": 0.02, "mpc": 0.6}[controller]
    assert np.allclose(plain[:, 1:].mean(axis=0), cool[:, 1:].mean(axis=0), atol=tol)
    metrics = json.loads((band_runs[controller, "cool"] / "metrics.json").read_text())["test"]
    bands = np.array([COOL, [20, 24], [20, 24]])
    per = metrics["per_building"]
    assert np.allclose(per["exceedance_pct"], exceedance_pct(cool, bands), atol=1e-4)
    assert np.allclose(per["discomfort_kh"], discomfort_kh(cool, bands), rtol=1e-4, atol=1e-3)


def test_the_reward_scores_each_house_on_its_own_band(tmp_path, data_dir):
    from coordbench.envs.parallel_env import DistrictParallelEnv
    from coordbench.envs.reward import RewardConfig

    env = DistrictParallelEnv(district=_district(tmp_path, [COOL, None, None]), period="test", data_dir=data_dir,
                              reward=RewardConfig(comfort_credit="own"))
    env.reset()
    _, rewards, _, _, infos = env.step({a: np.array([0.5, 0.0], np.float32) for a in env.agents})
    temps = np.array([infos[a]["indoor_temp_c"] for a in env.building_agents])
    viol = np.array([infos[a]["comfort_violation_k"] for a in env.building_agents])
    assert np.allclose(viol, violation_k(temps, np.array([COOL, [20, 24], [20, 24]])))
    comfort = np.array([infos[a]["reward_comfort"] for a in env.building_agents])
    assert np.allclose(comfort, -RewardConfig().w_comfort * viol)
