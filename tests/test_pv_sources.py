"""Where PV generation comes from (`pv_model.source`: pvwatts, dataset, none) and the dataset's
calendar year (`year`)."""

import numpy as np
import pytest
import yaml

from coordbench.envs import parallel_env
from coordbench.envs.district import DISTRICTS_DIR, DistrictConfigError, PeriodConfig, load_district
from coordbench.runner import simulate
from coordbench import registry


def _district(tmp_path, **changes):
    data = yaml.safe_load((DISTRICTS_DIR / "vermont3.yaml").read_text())
    data.update(changes)
    path = tmp_path / "d.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def test_march_falls_a_day_later_in_a_leap_year():
    p = PeriodConfig(start="03-01", days=1)
    assert p.start_step(24, 2018) == (31 + 28) * 24 and p.start_step(24, 2020) == (31 + 29) * 24
    assert PeriodConfig(start="02-01", days=1).start_step(24, 2020) == 31 * 24  # January is January


def test_no_pv_adds_exactly_the_pvwatts_generation_to_the_net_load(tmp_path, data_dir):
    """Same actions (the RBC's are deterministic in the observations, which PV does not change:
    the battery schedule is by the clock), so the loads differ by the PV generation alone."""
    runs = {}
    for source in ("pvwatts", "none"):
        env = parallel_env(district=load_district(_district(tmp_path, pv_model={"source": source})), period="test",
                           hvac_action="power")
        runs[source] = simulate(registry.get("rbc").make_config().build(env), env)
    assert np.all(runs["none"]["pv_kwh"] == 0) and np.all(runs["pvwatts"]["pv_kwh"] >= 0)
    assert runs["pvwatts"]["pv_kwh"].sum() > 1.0  # February sun on three roofs: some kWh
    np.testing.assert_allclose(runs["none"]["net_load_kwh"] - runs["pvwatts"]["net_load_kwh"],
                               runs["pvwatts"]["pv_kwh"], atol=1e-4)


def test_dataset_pv_on_a_dataset_without_it_and_a_wrong_year_are_one_line_errors(tmp_path, data_dir):
    with pytest.raises(DistrictConfigError, match="solar_generation is zero in every hour"):
        parallel_env(district=load_district(_district(tmp_path, pv_model={"source": "dataset"})), period="test")
    with pytest.raises(DistrictConfigError, match=r"year 2020, but weather\.epw holds 2018"):
        parallel_env(district=load_district(_district(tmp_path, year=2020)), period="test")
    with pytest.raises(DistrictConfigError, match="pv_model.source must be one of pvwatts, dataset, none"):
        load_district(_district(tmp_path, pv_model={"source": "sunny"}))
