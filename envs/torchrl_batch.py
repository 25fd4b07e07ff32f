"""District copies (envs/vector.py) as a TorchRL `EnvBase` of batch size [E], which TorchRL's
collectors, `rollout()` and transforms take without glue.

Layout (TorchRL's multi-agent convention, the group named "building" as `PettingZooWrapper`
names it in the README): `("building", "observation")` (E, N, O), `("building", "action")`
(E, N, 2) in the building agents' units (hvac, battery), `("building", "reward")` (E, N, 1),
the district `state` (E, S), and `done` / `terminated` / `truncated` (E, 1), shared by the
houses. Every copy ends its period at the same hour, so a reset resets all copies.
"""

from __future__ import annotations

import torch
from tensordict import TensorDict
from torchrl.data import Bounded, Categorical, Composite, Unbounded
from torchrl.envs import EnvBase

from .vector import DistrictVectorEnv

GROUP = "building"


class DistrictTorchRLEnv(EnvBase):
    """`DistrictTorchRLEnv(copies=E, district=..., period=...)`: the keyword arguments of `DistrictVectorEnv`."""

    def __init__(self, *, copies: int, **kwargs):
        super().__init__(batch_size=torch.Size([copies]))
        self.venv = DistrictVectorEnv(copies=copies, **kwargs)
        e, n = copies, self.venv.n_buildings
        o, s = self.venv.observation_space.shape[0], self.venv.state_space.shape[0]
        low = torch.as_tensor(self.venv.action_low, dtype=torch.float32).expand(e, n, 2)
        high = torch.as_tensor(self.venv.action_high, dtype=torch.float32).expand(e, n, 2)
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
                           "state": torch.from_numpy(self.venv.state()), **self._flags(done)}, batch_size=self.batch_size)

    def _reset(self, tensordict: TensorDict | None = None, **kwargs) -> TensorDict:
        return self._out(self.venv.reset(), False)

    def _step(self, tensordict: TensorDict) -> TensorDict:
        a = tensordict[GROUP, "action"].detach().cpu().numpy()
        obs, reward, done, _ = self.venv.step(a[..., 0], a[..., 1])
        return self._out(obs, done, reward)

    def _set_seed(self, seed: int | None) -> None:
        """The simulation is deterministic: a seed changes nothing (it seeds only the spec samplers' callers)."""
