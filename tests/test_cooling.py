"""Cooling seasons: the heat pump's cooling side on a summer district (`hvac_mode: cooling`),
the RBC's cooling law and the MPC's signed thermal model, on `vermont3_summer` (July train,
August test)."""

import dataclasses

import numpy as np
import pytest

from coordbench.envs import OBS_INDEX, parallel_env
from coordbench.envs.district import DistrictConfigError, district_from_dict, load_district
from coordbench.envs.hvac import COOLING_DESIGN_C, curve, power_fraction
from coordbench.runner import RunConfig, run

pytestmark = pytest.mark.xdist_group("test_cooling")  # its module-scoped fixtures are built once

SUMMER = "vermont3_summer"


def test_cooling_curve_and_power_fraction_by_hand():
    # Q = 2 |x| Q_d (T_out - 12) / 20; at T_out = 27 and x = -0.5: Q = 0.75 Q_d = 7.5 kW thermal
    # from Q_d = 10; at COP 3 that is 2.5 kW electric, a quarter of a 10 kW device, signed to cool.
    frac = power_fraction(np.array([-0.5, -1.0, 0.0]), 27.0, np.full(3, 3.0), np.full(3, 10.0),
                          np.array([10.0, 1.0, 10.0]), mode="cooling")
    np.testing.assert_allclose(frac, [-0.25, -1.0, 0.0])  # the second asks 5 kW of a 1 kW device: clipped
    assert curve(COOLING_DESIGN_C, "cooling") == 1.0 and curve(10.0, "cooling") == 0.0 and curve(10.0) > 0


def test_a_district_names_one_known_season():
    data = dataclasses.asdict(load_district(SUMMER)) | {"hvac_mode": "spring"}
    data["periods"] = {k: dict(v) for k, v in data["periods"].items()}
    data["buildings"] = list(data["buildings"])
    with pytest.raises(DistrictConfigError, match="hvac_mode must be one of heating, cooling, both, got 'spring'"):
        district_from_dict(data)
    assert load_district("vermont25").hvac_mode == "heating" and load_district("vermont25_summer").hvac_mode == "cooling"


def test_the_dataset_must_allow_the_season(data_dir, monkeypatch):
    # CityLearn ignores a cooling action in an hour whose dataset hvac_mode is 2 (heating only):
    # such a district is refused when it is built, naming the house and the hour.
    import citylearn.building

    real = citylearn.building.Building.__init__

    def heating_only(self, *args, **kwargs):
        real(self, *args, **kwargs)
        self.energy_simulation.hvac_mode[30] = 2

    monkeypatch.setattr(citylearn.building.Building, "__init__", heating_only)
    with pytest.raises(DistrictConfigError, match=r"hvac_mode is 'cooling', but .*112208's dataset hvac_mode is 2 "
                                                  r"at window step 30"):
        parallel_env(district=SUMMER, period="train", hvac_action="power")


def test_cooling_actions_are_negative_and_cool_the_house(data_dir):
    env = parallel_env(district=SUMMER, period="train", hvac_action="power")
    space = env.action_space("building_0")
    assert space.low[0] == -1.0 and space.high[0] == 0.0
    obs, _ = env.reset()
    assert all(o[OBS_INDEX["hvac_mode"]] == -1.0 for o in obs.values())
    assert np.all(env.hvac_nominal_kw == [b.cooling_device.nominal_power for b in env.citylearn_env.buildings])
    # From the same state, full cooling leaves every house colder an hour later than none, and
    # draws the device's electric power; a positive (heating) action is clipped to 0 and counted.
    temps, hvac = {}, {}
    for u in (0.0, -1.0, 0.5):
        env.reset()
        _, _, _, _, infos = env.step({a: np.array([u, 0.0], np.float32) for a in env.agents})
        temps[u] = np.array([infos[a]["indoor_temp_c"] for a in env.building_agents])
        hvac[u] = np.array([infos[a]["hvac_kwh"] for a in env.building_agents])
        if u > 0:
            assert all(infos[a]["clipped_actions"] == 1 for a in env.building_agents)
    assert np.all(temps[-1.0] < temps[0.0] - 1.0), temps
    np.testing.assert_array_equal(temps[0.5], temps[0.0])
    np.testing.assert_allclose(hvac[-1.0], env.hvac_nominal_kw, rtol=1e-6)  # 1 h at full electric power
    np.testing.assert_allclose(hvac[0.0], 0.0, atol=1e-9)


def test_midpoint_of_the_cooling_curve_keeps_every_house_near_the_band(data_dir):
    # August, never seen by the calibration (July only); the heating (here: cooling) curve's meaning.
    env = parallel_env(district=SUMMER, period="test", hvac_action="heating_curve")
    assert np.all(env.design_load_kw > 0)
    env.reset()
    viol = []
    while env.agents:
        _, _, _, _, infos = env.step({a: np.array([-0.5, 0.0], np.float32) for a in env.agents})
        viol.append([infos[a]["comfort_violation_k"] for a in env.building_agents])
    within = (np.array(viol) <= 1.0).mean(axis=0)
    assert within.min() >= 0.9, within


@pytest.fixture(scope="module")
def summer_runs(tmp_path_factory, data_dir):
    out = tmp_path_factory.mktemp("summer")
    return {c: (out / c, run(RunConfig(controller=c, district=SUMMER), out / c)) for c in ("rbc", "mpc")}


class _NoCooling:
    def reset(self, env):
        pass

    def act(self, observations, infos=None):
        return {a: np.zeros(2, np.float32) for a in observations}


def test_rbc_and_mpc_keep_a_summer_district_mostly_in_band(summer_runs, data_dir):
    # A heat pump that does not cool (what the heating-only RBC did in summer: its feed-forward is
    # 0 above 20 degC) leaves the houses above the band most hours. Measured on vermont3_summer,
    # August: no cooling 84.0 % of house-hours out of band, RBC 6.25 %, MPC 0.0 %.
    from coordbench.metrics import exceedance_pct
    from coordbench.runner import simulate

    env = parallel_env(district=SUMMER, period="test", hvac_action="power")
    off = exceedance_pct(simulate(_NoCooling(), env)["indoor_temp_c"], env.comfort_band).mean()
    rbc, mpc = (summer_runs[c][1]["test"] for c in ("rbc", "mpc"))
    assert off > 40.0
    assert rbc["exceedance_pct"] < 15.0 and mpc["exceedance_pct"] < 15.0
    assert mpc["controller"]["fallbacks"] == 0
    assert mpc["cvrmse"] < rbc["cvrmse"]  # and it tracks the reference better


def test_mpc_identifies_a_cooling_model_on_july(summer_runs):
    # Signed energy: cooling is E < 0, so the gain c is positive in a cooling house as in a heating one.
    from coordbench.mpc import identify
    from coordbench.results import read_run

    folder, metrics = summer_runs["mpc"]
    model = identify.ThermalModel.load(folder / "controller" / "thermal_model.json")
    assert np.all(model.c > 0) and np.all((model.a > 0) & (model.a < 1))
    assert all(0 < row["rmse_1_train_k"] < 2 for row in metrics["train"]["controller"]["identification_fit"])
    tr = read_run(folder).traces
    assert tr.hvac_action.between(-1, 0).all() and (tr.hvac_action < -1e-3).mean() > 0.5  # it does cool
    assert (tr.hvac_kwh >= -1e-9).all()  # and cooling draws electricity
