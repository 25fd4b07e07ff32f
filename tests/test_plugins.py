"""Outside packages register controllers through the `coordbench.controllers` entry-point group."""

import logging
import textwrap

import numpy as np

from coordbench import registry
from coordbench.envs import parallel_env
from coordbench.results import read_run
from coordbench.runner import RunConfig, run

PLUGIN = '''
"""A one-file algorithm from outside coordbench: heat pumps at a fixed fraction, batteries idle."""
from dataclasses import dataclass

import numpy as np

from coordbench.controller import Controller
from coordbench.registry import register


@register("fixed_fraction_test_plugin")
@dataclass(frozen=True, kw_only=True)
class FixedFractionConfig:
    """Every heat pump at a fixed fraction of nominal power; batteries idle."""

    fraction: float = 0.4
    hvac_action = "power"  # acts in CityLearn's meaning of the hvac action, not the heating curve

    def build(self, env):
        return FixedFraction(self.fraction, env)


class FixedFraction(Controller):  # reset and act; every other hook keeps its default
    def __init__(self, fraction, env):
        self.fraction = fraction
        self.reset(env)

    def reset(self, env):
        self.agents = list(env.building_agents)

    def act(self, observations, infos=None):
        return {a: np.array([self.fraction, 0.0], np.float32) for a in self.agents}
'''


def _install_fake_distribution(root, monkeypatch):
    """What `pip install` of a plugin package leaves behind: its module and a dist-info folder
    whose entry_points.txt names the module under coordbench's group."""
    (root / "cb_fixed_fraction_plugin.py").write_text(textwrap.dedent(PLUGIN))
    info = root / "cb_fixed_fraction_plugin-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: cb-fixed-fraction-plugin\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text("[coordbench.controllers]\nfixed_fraction = cb_fixed_fraction_plugin\n")
    monkeypatch.syspath_prepend(str(root))


def test_entry_point_plugin_is_registered_and_runs(tmp_path, monkeypatch, data_dir):
    assert "fixed_fraction_test_plugin" not in registry.controllers()
    (tmp_path / "site").mkdir()
    _install_fake_distribution(tmp_path / "site", monkeypatch)
    spec = registry.get("fixed_fraction_test_plugin")
    assert spec.description.startswith("Every heat pump at a fixed fraction")
    m = run(RunConfig(controller="fixed_fraction_test_plugin", district="vermont3", options={"fraction": 0.25}),
            tmp_path / "run")
    tr = read_run(tmp_path / "run").traces
    assert np.allclose(tr.hvac_action, 0.25) and np.allclose(tr.battery_action, 0.0)
    # Batteries idle and heat pumps at a quarter: the recorded heat-pump energy is 0.25 P every hour.
    nominal = parallel_env(district="vermont3", period="test").hvac_nominal_kw
    test = tr[tr.period == "test"]
    np.testing.assert_allclose(test.hvac_kwh.to_numpy(), 0.25 * nominal[test.building.to_numpy()], rtol=1e-4)
    assert m["test"]["nmbe"] != 0.0
    # the hooks it left to their defaults leave nothing behind: no saved controller, no log, no summary
    assert not (tmp_path / "run" / "controller").exists() and not (tmp_path / "run" / "controller_log.csv").exists()
    assert "controller" not in m["test"]


def test_broken_plugin_is_skipped_with_a_warning(tmp_path, monkeypatch, caplog):
    info = tmp_path / "cb_broken-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: cb-broken\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text("[coordbench.controllers]\nbroken = cb_module_that_does_not_exist\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    # caplog listens on the root logger, which the CLI's log set-up (coordbench.logs) cuts off
    monkeypatch.setattr(logging.getLogger("coordbench"), "propagate", True)
    names = registry.controllers()
    assert "rbc" in names and "mpc" in names
    assert "cb_module_that_does_not_exist" in caplog.text and "failed to load" in caplog.text


def _spec(cls):
    """A throwaway registration whose build returns an instance of `cls`."""
    from dataclasses import dataclass

    @dataclass(frozen=True, kw_only=True)
    class Cfg:
        def build(self, env):
            return cls()

    return registry.ControllerSpec(name=f"contract_{cls.__name__}", config_cls=Cfg)


def test_the_contract_refuses_duck_typed_incomplete_and_misspelt_controllers(data_dir):
    import pytest

    from coordbench.controller import Controller

    env = parallel_env(district="vermont3", period="train")

    class Duck:  # the old protocol: reset and act, no base class
        def reset(self, env): ...
        def act(self, observations, infos=None): ...

    class NoAct(Controller):
        def reset(self, env): ...

    class Misspelt(Controller):
        def reset(self, env): ...
        def act(self, observations, infos=None): ...
        def diagnostic(self, env, traces):  # would have been skipped without a word
            return {"fallbacks": 3}

    class Fine(Misspelt):
        def diagnostics(self, env, traces):
            return {"fallbacks": 3}

        def seed_actions(self, i, obs):  # an ordinary method, not a near miss of a hook
            return None

    for cls, message in ((Duck, "does not subclass coordbench.controller.Controller"),
                         (NoAct, "NoAct does not define act"),
                         (Misspelt, r"Misspelt.diagnostic\(\) is not a hook .*did you mean diagnostics\(\)")):
        with pytest.raises(TypeError, match=message):
            _spec(cls).build(_spec(cls).make_config(), env)
    with pytest.raises(TypeError, match="did you mean"):  # a subclass keeps its parent's near miss
        _spec(Fine).build(_spec(Fine).make_config(), env)

    class Good(Controller):
        def reset(self, env): ...
        def act(self, observations, infos=None): ...
        def seed_actions(self, i, obs): ...

    ctrl = _spec(Good).build(_spec(Good).make_config(), env)
    assert ctrl.diagnostics(env, {}) == {} and ctrl.step_log() == [] and not ctrl.resumable
    assert not Good.overrides("fit") and Good.overrides("act")
