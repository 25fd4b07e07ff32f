"""Per-group assignment: the building agents driven by one registered controller and the env's
`central` agent by another, in the env's central mode. This is how the hybrid is expressed
(`building` -> I-SAC on heat pumps, `central` -> the battery MPC), and any other pairing can be
run the same way, e.g. `coordbench run --controller grouped --option building='"mappo"'`.

A learner in the `building` group trains with the `central` controller acting beside it (its
`fit` gets it as `partner`); a fitting controller in `central` (e.g. an MPC that identifies
models) is fitted first.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from coordbench.envs.parallel_env import CENTRAL
from coordbench.envs.reward import RewardConfig

from . import registry
from .controller import Controller


# Not in the default leaderboard: its default pairing (RBC thermostat + battery MPC) is `battery_mpc`.
@registry.register("grouped", learns=True, needs_state=True, drives=("building", "central"), central_agent=True,
                   in_leaderboard=False)
@dataclass(frozen=True, kw_only=True)
class GroupedConfig:
    """Per-group assignment: `building` agents by one controller, `central` (all batteries) by another."""

    building: str = "rbc"
    central: str = "battery_mpc"
    building_options: dict = field(default_factory=dict)
    central_options: dict = field(default_factory=dict)

    # The env options come from the building controller: it sets the heat pumps and gets the reward.
    def _building_config(self):
        return registry.get(self.building).make_config(self.building_options)

    @property
    def hvac_action(self) -> str | None:
        return getattr(self._building_config(), "hvac_action", None)

    @property
    def comfort_credit(self) -> str:
        return getattr(self._building_config(), "comfort_credit", "shared")

    @property
    def tracking_credit(self) -> str:
        return getattr(self._building_config(), "tracking_credit", "shared")

    @property
    def w_track(self) -> float:
        return getattr(self._building_config(), "w_track", RewardConfig.w_track)

    @property
    def comfort_margin_k(self) -> float | tuple[float, float]:
        return getattr(self._building_config(), "comfort_margin_k", 0.0)

    @property
    def observe_loop(self) -> bool:
        return getattr(self._building_config(), "observe_loop", False)

    def _part(self, group: str, env):
        name, options = (self.building, self.building_options) if group == "building" else \
            (self.central, self.central_options)
        spec = registry.get(name)
        if group not in spec.drives:
            raise ValueError(f"controller {name!r} cannot drive the {group!r} group (it drives {list(spec.drives)})")
        return spec, spec.make_config(options)

    def build(self, env) -> "Grouped":
        (b_spec, building), (c_spec, central) = self._part("building", env), self._part("central", env)
        return Grouped(b_spec.build(building, env), c_spec.build(central, env))

    def build_seeds(self, envs: list) -> "GroupedSeeds":
        """For seeds trained together: the building learner stacked over seeds, a central controller per copy."""
        spec, building = self._part("building", envs[0])
        if not spec.seeds_together:
            raise ValueError(f"building controller {self.building!r} cannot train seeds together")
        c_spec, central = self._part("central", envs[0])
        return GroupedSeeds(building.build_seeds(envs), [c_spec.build(central, env) for env in envs])


class Grouped(Controller):
    def __init__(self, building: Controller, central: Controller):
        self.building, self.central = building, central

    @property
    def resumable(self) -> bool:
        return self.building.resumable

    def fit(self, env, budget=None, seed: int = 0, checkpoint=None) -> None:
        self.central.fit(env, budget=budget, seed=seed)
        if self.building.overrides("fit"):
            extra = {"checkpoint": checkpoint} if self.building.resumable else {}
            self.building.fit(env, budget=budget, seed=seed, partner=self.central, **extra)

    def reset(self, env) -> None:
        self.building.reset(env)
        self.central.reset(env)
        self.agents = list(env.building_agents)

    def act(self, observations, infos=None) -> dict:
        mine = self.building.act(observations, infos)
        out = {a: mine[a] for a in self.agents}
        out[CENTRAL] = self.central.act(observations, infos)[CENTRAL]
        return out

    def save(self, folder: Path) -> None:
        for group, part in (("building", self.building), ("central", self.central)):
            if part.overrides("save"):
                part.save(Path(folder) / group)

    def load(self, folder: Path) -> None:
        for group, part in (("building", self.building), ("central", self.central)):
            if part.overrides("save"):  # what it saved, it loads
                part.load(Path(folder) / group)

    def diagnostics(self, env, traces: dict) -> dict:
        """The central controller's diagnostics (e.g. MPC fallbacks), the building one's under `building`."""
        out = dict(self.central.diagnostics(env, traces))
        building = self.building.diagnostics(env, traces)
        if building:
            out["building"] = building
        return out

    def step_log(self) -> list[dict]:
        return self.central.step_log()

    def input_normalizer(self):
        """The building controller's (the learner's, in the hybrid)."""
        return self.building.input_normalizer()


class GroupedSeeds:
    """The seeds of a grouped controller trained together: one stacked building learner, each
    seed's own central controller (fitted on its own district copy) as its partner."""

    def __init__(self, building, centrals: list):
        self.building, self.centrals = building, centrals

    def fit_seeds(self, envs: list, budget, seeds: list[int], checkpoint=None) -> None:
        for central, env, seed in zip(self.centrals, envs, seeds):
            central.fit(env, budget=budget, seed=seed)
        self.building.fit_seeds(envs, budget, seeds, partners=self.centrals, checkpoint=checkpoint)

    def seed_view(self, i: int, env) -> Grouped:
        return Grouped(self.building.seed_view(i, env), self.centrals[i])
