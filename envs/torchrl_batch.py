"""District copies as a TorchRL `EnvBase` of batch size [E], which TorchRL's collectors,
`rollout()` and transforms take without glue: a thin face of the array-level district
`envs/core.py` (E copies), the same copies `envs/vector.py` steps.

Layout (TorchRL's multi-agent convention, the group named "building" as `PettingZooWrapper`
names it in docs/environment.md): `("building", "observation")` (E, N, O), `("building", "action")`
(E, N, 2) in the building agents' units (hvac, battery), `("building", "reward")` (E, N, 1),
the district `state` (E, S), and `done` / `terminated` / `truncated` (E, 1), shared by the
houses. Every copy ends its period at the same hour, so a reset resets all copies.
"""

from __future__ import annotations

import torch
from tensordict import TensorDict
from torchrl.data import Bounded, Categorical, Composite, Unbounded
from torchrl.envs import EnvBase

from .core import DistrictCore, check_copies

GROUP = "building"


class DistrictTorchRLEnv(EnvBase):
    """`DistrictTorchRLEnv(copies=E, district=..., period=...)`: the keyword arguments of `DistrictVectorEnv`
    (`observe_loop=True` among them: the observation and the state end with the setpoint loop's x)."""

    def __init__(self, *, copies: int, backend: str = "fast", hvac_action: str | None = None, **kwargs):
        super().__init__(batch_size=torch.Size([copies]))
        check_copies(copies, backend)
        if hvac_action is not None:
            kwargs["hvac_action"] = hvac_action
        self.core = DistrictCore(copies=copies, backend=backend, **kwargs)
        e, n = copies, self.core.n_buildings
        o, s = len(self.core.observation_names), len(self.core.state_names)
        low = torch.as_tensor(self.core.action_low, dtype=torch.float32).expand(e, n, 2)
        high = torch.as_tensor(self.core.action_high, dtype=torch.float32).expand(e, n, 2)
        self.observation_spec = Composite(
            {GROUP: Composite(observation=Unbounded(shape=(e, n, o)), shape=(e, n)), "state": Unbounded(shape=(e, s))},
            shape=(e,))
        self.action_spec = Composite({GROUP: Composite(action=Bounded(low=low, high=high, shape=(e, n, 2)),
                                                       shape=(e, n))}, shape=(e,))
        self.reward_spec = Composite({GROUP: Composite(reward=Unbounded(shape=(e, n, 1)), shape=(e, n))}, shape=(e,))
        flag = lambda: Categorical(2, shape=(e, 1), dtype=torch.bool)  # noqa: E731
        self.done_spec = Composite(done=flag(), terminated=flag(), truncated=flag(), shape=(e,))

    def _flags(self, done: bool) -> dict:
        full = torch.full((*self.batch_size, 1), done, dtype=torch.bool)
        return {"done": full, "terminated": full.clone(), "truncated": torch.zeros_like(full)}

    def _out(self, obs, done: bool, reward=None) -> TensorDict:
        group = {"observation": torch.from_numpy(obs)}
        if reward is not None:
            group["reward"] = torch.as_tensor(reward, dtype=torch.float32)[..., None]
        return TensorDict({GROUP: TensorDict(group, batch_size=obs.shape[:2]),
                           "state": torch.from_numpy(self.core.state()), **self._flags(done)},
                          batch_size=self.batch_size)

    def _reset(self, tensordict: TensorDict | None = None, **kwargs) -> TensorDict:
        self.core.reset()
        return self._out(self.core.observations(), False)

    def _step(self, tensordict: TensorDict) -> TensorDict:
        a = tensordict[GROUP, "action"].detach().cpu().numpy()
        (hvac, _), (battery, _) = self.core.clip(a[..., 0], 0), self.core.clip(a[..., 1], 1)
        reward = self.core.step(hvac, battery)
        return self._out(self.core.observations(), self.core.done, reward)

    def _set_seed(self, seed: int | None) -> None:
        """The simulation is deterministic: a seed changes nothing (it seeds only the spec samplers' callers)."""
