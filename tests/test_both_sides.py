"""Both sides of the heat pump in one period (`hvac_mode: both`, the California districts): the
action in [-1, 1] with CityLearn's sign, the setpoint loop that heats below its setpoint and
cools above it, the RBC's dual thermostat, the MPC's two inputs and two gains, and the fixed
controllers keeping California houses in band in winter and in summer (the fast backend's
parity with CityLearn in `both` is in tests/test_fast_backend.py)."""

import dataclasses
import json
from types import SimpleNamespace

import numpy as np
import pytest

from coordbench.agents.rbc import RBC, RBCConfig
from coordbench.envs import OBS_INDEX, parallel_env
from coordbench.envs.district import DistrictConfigError, district_from_dict, load_district
from coordbench.envs.hvac import SETPOINT_GAIN_BOTH_PER_KH, hvac_fraction, setpoint_curve_action
from coordbench.mpc.identify import ThermalData, ThermalModel, fit
from coordbench.mpc.qp import DistrictQP, Weights
from coordbench.results import read_run
from coordbench.runner import RunConfig, run

pytestmark = pytest.mark.xdist_group("test_both_sides")  # its module-scoped runs are made once

WINTER, SUMMER = "california3", "california3_summer"


def _data(name: str) -> dict:
    data = dataclasses.asdict(load_district(name))
    data["periods"] = {k: dict(v) for k, v in data["periods"].items()}
    data["buildings"] = [{k: v for k, v in b.items() if v is not None} for b in data["buildings"]]
    return data


def test_a_district_that_does_both_spans_minus_one_to_one():
    d = load_district(WINTER)
    assert (d.hvac_mode, d.hvac_bounds, d.hvac_sides, d.hvac_sign) == ("both", (-1.0, 1.0), ("heating", "cooling"), 0)
    # the range's point x towards more heat: the middle of [-1, 1] is 0, the band's middle as a setpoint
    assert [d.hvac_action_at(x) for x in (0.0, 0.5, 1.0)] == [-1.0, 0.0, 1.0]
    assert load_district("vermont25").hvac_action_at(0.25) == 0.25
    assert load_district("vermont25_summer").hvac_action_at(0.25) == -0.25
    # the site's design temperatures: California's written out; the SPEC's defaults left out of the record
    assert (d.heating_design_c, d.cooling_design_c) == (3.3, 25.6) and d.to_dict()["heating_design_c"] == 3.3
    assert "heating_design_c" not in load_district("vermont25").to_dict()
    with pytest.raises(DistrictConfigError, match="heating_design_c .* must be below cooling_design_c"):
        district_from_dict(_data(WINTER) | {"heating_design_c": 26.0})
    with pytest.raises(DistrictConfigError, match="cooling_design_c must be a number of degC"):
        district_from_dict(_data(WINTER) | {"cooling_design_c": "hot"})


def test_each_sign_runs_its_own_sides_load_curve_by_hand():
    # At T_out = 16 degC the heating curve is (20 - 16) / 40 = 0.1, the cooling curve
    # (16 - 12) / 20 = 0.2. x = +0.5 heats: Q = 2 (0.5) 20 kW (0.1) = 2 kW thermal, at COP 4 of a
    # 1 kW device: 0.5. x = -0.5 cools: Q = 2 (0.5) 5 kW (0.2) = 1 kW, at COP 2 of a 2 kW device: -0.25.
    ones = np.ones(2)
    frac = hvac_fraction(np.array([0.5, -0.5]), 16.0, {"heating": 4 * ones, "cooling": 2 * ones},
                         {"heating": 20 * ones, "cooling": 5 * ones}, {"heating": 1 * ones, "cooling": 2 * ones}, "both")
    np.testing.assert_allclose(frac, [0.5, -0.25])


def test_the_setpoint_loop_heats_below_its_setpoint_and_cools_above_it():
    # band [20, 24]: action 0 is a 22 degC setpoint, +1 is 24, -0.5 is 21. The loop's x is the
    # signed power fraction: from 0.05 heating, a house at 23 degC (1 K above 22) moves it by
    # -g, and a second such hour takes it across zero to cooling.
    g = SETPOINT_GAIN_BOTH_PER_KH
    x = setpoint_curve_action(np.zeros(1), np.array([23.0]), (20.0, 24.0), np.array([0.05]), "both")
    np.testing.assert_allclose(x, [0.05 - g])
    x = setpoint_curve_action(np.zeros(1), np.array([23.0]), (20.0, 24.0), x, "both")
    assert x[0] == pytest.approx(0.05 - 2 * g) and x[0] < 0  # now cooling
    x = setpoint_curve_action(np.array([1.0, -0.5]), np.array([22.0, 22.0]), (20.0, 24.0), np.zeros(2), "both")
    np.testing.assert_allclose(x, [2 * g, -g])  # 24 degC asks for heat, 21 degC for cooling
    np.testing.assert_array_equal(setpoint_curve_action(np.zeros(1), np.array([0.0]), (20, 24), np.ones(1), "both"),
                                  [1.0])  # within [-1, 1]


def _rbc(band=(20.0, 24.0)) -> RBC:
    district = load_district(WINTER)
    env = SimpleNamespace(building_agents=["building_0"], central_agent=False, house_bands=band, hvac_mode="both",
                          hvac_sign=0, district=district, battery_capacity_kwh=np.ones(1), battery_nominal_kw=np.ones(1))
    return RBC(RBCConfig(), env)


def test_the_rbc_is_a_dual_thermostat_on_a_ladder_by_hand():
    # T_out = 16 degC, design temperatures 3.3 / 25.6 (california3): heating a_ff = 0.7 (20 - 16) /
    # (20 - 3.3) = 0.16766, cooling a_ff = 0.4 (16 - 12) / (25.6 - 12) = 0.11765.
    heat, cool = 0.7 * 4 / 16.7, 0.4 * 4 / 13.6
    rungs = {2: heat * 1.3, 1: heat * 0.7, -1: -cool * 0.3, -2: -cool * 1.7}
    rbc = _rbc()
    # starts on heating high in the band's lower half; above the band it steps one rung an hour
    # towards cooling high, holds inside the band, and climbs back one rung an hour below it.
    temps = [21.0, 25.0, 25.0, 25.0, 25.0, 22.0, 19.0, 19.0, 19.0, 19.0, 23.0]
    expect = [2, 1, -1, -2, -2, -2, -1, 1, 2, 2, 2]
    got = [float(rbc.hvac(np.array([t]), np.array([16.0]))[0]) for t in temps]
    np.testing.assert_allclose(got, [rungs[r] for r in expect], rtol=1e-12)
    # outside the curves' range a side gives nothing: at 30 degC no heating, at 5 degC no cooling
    rbc = _rbc()
    assert rbc.hvac(np.array([21.0]), np.array([30.0]))[0] == 0.0  # heating high at T_out above 20 degC
    rbc = _rbc()
    assert rbc.hvac(np.array([23.0]), np.array([5.0]))[0] == 0.0  # cooling high at T_out below 12 degC


def test_each_sign_drives_its_own_device(data_dir):
    env = parallel_env(district=WINTER, period="train", hvac_action="power")
    space = env.action_space("building_0")
    assert (space.low[0], space.high[0]) == (-1.0, 1.0)
    obs, _ = env.reset()
    assert all(o[OBS_INDEX["hvac_mode"]] == 0.0 for o in obs.values())
    devices = env.citylearn_env.buildings
    np.testing.assert_array_equal(env.side_nominal_kw["heating"], [b.heating_device.nominal_power for b in devices])
    np.testing.assert_array_equal(env.side_nominal_kw["cooling"], [b.cooling_device.nominal_power for b in devices])
    assert env.hvac_nominal_kw is None  # two devices: no one nominal power
    temps, kwh = {}, {}
    for u in (-1.0, 0.0, 1.0):
        env.reset()
        _, _, _, _, infos = env.step({a: np.array([u, 0.0], np.float32) for a in env.agents})
        temps[u] = np.array([infos[a]["indoor_temp_c"] for a in env.building_agents])
        kwh[u] = np.array([infos[a]["hvac_kwh"] for a in env.building_agents])
    assert np.all(temps[-1.0] < temps[0.0]) and np.all(temps[0.0] < temps[1.0])
    assert np.all(kwh[0.0] == 0)
    # each side's electric energy is its own device's nominal power for the hour
    np.testing.assert_allclose(kwh[1.0], env.side_nominal_kw["heating"], rtol=1e-5)
    np.testing.assert_allclose(kwh[-1.0], env.side_nominal_kw["cooling"], rtol=1e-5)


def test_identification_fits_a_gain_per_side():
    rng = np.random.default_rng(0)
    k = 400
    e = rng.uniform(-2, 2, (k, 1))  # signed electric energy, kWh
    t_out = rng.uniform(0, 20, k)
    temp = np.empty((k + 1, 1))
    temp[0] = 21.0
    for j in range(k):
        temp[j + 1] = 0.9 * temp[j] + 0.05 * t_out[j] + 0.5 * max(e[j, 0], 0) + 0.2 * min(e[j, 0], 0) + 1.5
    model = fit(ThermalData(temp_c=temp, t_out_c=t_out, hvac_kwh=e), both=True)
    np.testing.assert_allclose([model.a[0], model.b[0], model.c[0], model.c_cool[0], model.d[0]],
                               [0.9, 0.05, 0.5, 0.2, 1.5], atol=1e-8)
    assert ThermalModel.from_dict(model.to_dict()).c_cool[0] == model.c_cool[0]
    # one side only (fewer than 24 cooling hours): one gain serves both
    heat_only = np.abs(e)
    heat_only[:10] *= -1
    one = fit(ThermalData(temp_c=temp, t_out_c=t_out, hvac_kwh=heat_only), both=True)
    assert one.c_cool[0] == one.c[0]
    assert fit(ThermalData(temp_c=temp, t_out_c=t_out, hvac_kwh=e)).c_cool is None  # a one-side district's model


def test_the_mpc_never_plans_heating_and_cooling_at_once():
    # A reference far above the load pays for energy burnt by heating and cooling at once, with
    # no net heat; CityLearn could not apply such a plan (one signed action per house and hour).
    n, h = 3, 6
    model = ThermalModel(a=np.full(n, 0.9), b=np.full(n, 0.05), c=np.full(n, 0.5), d=np.full(n, 1.4),
                         c_cool=np.full(n, 0.4))
    qp = DistrictQP(hvac_kw=np.full(n, 2.0), cool_kw=np.full(n, 1.5), battery_kwh=np.full(n, 5.0),
                    battery_kw=np.full(n, 2.5), band=(20.0, 24.0), horizon=h, weights=Weights(), model=model,
                    hvac_bounds=(-1.0, 1.0))
    state = dict(soc0=np.full(n, 0.5), other_load_kwh=np.full(h, 1.0), reference_kwh=np.full(h, 30.0),
                 temp0_c=np.full(n, 22.0), t_out_c=np.full(h, 10.0), offset_k=np.zeros(n), hvac_prev=np.zeros(n))
    # the relaxed plan (every side allowed in every hour) does heat and cool at once ...
    sol = qp.solve(**state)
    qp.allow_heat.value = qp.allow_cool.value = np.ones(n * h)
    assert qp._solve_once(True) == "optimal"
    assert np.max(np.minimum(qp.u_heat.value, -qp.u_cool.value)) > 0.1
    # ... the applied one never does, and still keeps every house in its band
    qp.solve(**state)
    assert sol.ok and np.all(np.minimum(np.abs(qp.u_heat.value), np.abs(qp.u_cool.value)) < 1e-6)
    assert np.all(qp.problem.var_dict["temp_c"].value > 20.0 - 1e-4)


@pytest.fixture(scope="module")
def california_runs(tmp_path_factory, data_dir):
    out = tmp_path_factory.mktemp("california")
    runs = {}
    for d in (WINTER, SUMMER):
        for c in ("rbc", "midpoint", "mpc"):
            run(RunConfig(controller=c, district=d), out / d / c)
            runs[(d, c)] = read_run(out / d / c)
    return runs


@pytest.mark.parametrize("district", [WINTER, SUMMER])
@pytest.mark.parametrize("controller", ["rbc", "midpoint", "mpc"])
def test_fixed_controllers_keep_california_houses_in_band(district, controller, california_runs):
    r = california_runs[(district, controller)]
    assert r.metrics["test"]["exceedance_pct"] <= 15.0
    t = r.traces[r.traces.period == "test"]
    if controller != "midpoint":  # its traces hold the setpoint action (0), the others the heat pump's
        assert (t.hvac_action > 0.01).any() and (t.hvac_action < -0.01).any()  # both sides within the period


def test_an_mpc_recorded_before_the_design_temperatures_moved_reads_as_the_same_settings(tmp_path):
    # The RBC's t_design_c / t_cool_design_c became heat_design_c / cool_design_c (null: the
    # district's, the SPEC's -20 / 32 on Vermont). A nested config (the MPC's fallback RBC) is read
    # as a top-level setting is: a key added since counts at its default, a removed key is not compared.
    from coordbench import registry
    from coordbench.runner import env_options, setting_differences

    cfg = RunConfig(controller="mpc", district="vermont3")
    controller = registry.get("mpc").make_config({})
    now = json.loads(json.dumps(dataclasses.asdict(controller), default=str))
    options = json.loads(json.dumps(env_options(controller)))
    old = json.loads(json.dumps(now))
    fallback = old["fallback"]
    del fallback["heat_design_c"], fallback["cool_design_c"]
    fallback |= {"t_design_c": -20.0, "t_cool_design_c": 32.0}
    assert setting_differences({"controller_config": old, "env_options": options}, cfg, tmp_path) == []
    fallback["gain"] = 0.8  # a setting that did change is still found
    assert [d.split("=")[0] for d in setting_differences({"controller_config": old, "env_options": options}, cfg, tmp_path)] == ["fallback"]
