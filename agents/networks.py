"""Per-building networks for MAPPO (and TorchRL's reference SAC), batched over the agent
dimension, and what every learner shares: the observation normaliser and the thread settings.

Every building has its own parameters (no sharing: independent learners; MAPPO's
`share_actor` variant is the exception), but the N networks
are one `MultiAgentMLP` evaluated with `vmap`, so one forward/backward pass serves all agents
(I-SAC stacks its own: agents/batched.py).
Observations are normalised before they reach a network (`Normalizer`: constant features
dropped, the rest clipped to +-5 standard deviations), with statistics frozen after the first
(random) episode and saved in the checkpoint (inside the networks, the loss modules'
copies of the critics would keep stale statistics).
"""

from __future__ import annotations

import torch
from tensordict.nn import NormalParamExtractor, TensorDictModule
from torch import nn
from torchrl.modules import MultiAgentMLP, ProbabilisticActor, TanhNormal

GROUP = "agents"  # the TensorDict group of the building agents


def keep_freed_memory() -> None:
    """Ask glibc to keep freed memory for reuse instead of returning it to the OS.

    An update allocates and frees tensors of megabytes dozens of times; by default glibc maps
    each from the OS and unmaps it when freed, so every allocation page-faults its memory back
    in, which cost a quarter of an I-SAC update's time here (43.7 -> 34.5 ms on vermont25). The
    process then keeps its peak heap (tens of MB for the learners). No-op off glibc."""
    import ctypes
    import ctypes.util
    import sys

    if not sys.platform.startswith("linux"):
        return
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        m_trim_threshold, m_top_pad, m_mmap_threshold = -1, -2, -3  # glibc's mallopt parameters
        for param, value in ((m_mmap_threshold, 32 << 20), (m_trim_threshold, 1 << 30), (m_top_pad, 64 << 20)):
            libc.mallopt(param, value)  # 32 MB: the largest mmap threshold glibc accepts
    except (OSError, AttributeError):
        pass


def scale_floor(names, comfort_band_c) -> torch.Tensor:
    """The smallest scale each input may get from a fit, in its own units: half the comfort band's
    width [K] for an indoor temperature, none (0) for the others.

    Why: in the `setpoint` meaning the loop holds the random warm-up's houses within about 0.6 K of
    their mean (std, vermont25 January), so a house 3 K out of band in February would read z = 5-8
    at the fitted scale (the RBC's February: 7.7, the band's middle held: 7.3); with the floor, half
    the band is one standard deviation in every meaning (in `heating_curve` the fitted std, 2.1-6.1 K
    on vermont25, is already wider)."""
    half = (comfort_band_c[1] - comfort_band_c[0]) / 2
    return torch.tensor([half if n == "indoor_temp_c" else 0.0 for n in names])


class Normalizer(nn.Module):
    """x -> clip((x - loc) / scale, -CLIP, CLIP) with per-agent, per-feature statistics (buffers, saved
    with the model), fitted once on the random warm-up episode.

    A feature that never varies in the fit data gets gain 0, not unit scale: its weights can learn
    nothing about it, so whatever value it takes later (the constant reference r_k is 125 kWh in
    January and 87 kWh in February on vermont25, z = -38 at unit scale) must not reach the network.
    Inputs outside the training range are clipped to +-CLIP standard deviations. It also keeps
    the range of the inputs training fed the policy (`seen`; the input check, coordbench/inputs.py):
    a randomised training (e.g. `reference_spread`) shows it values its frozen January does not."""

    CLIP = 5.0
    _SEEN = ("seen_lo", "seen_hi")

    def __init__(self, n_agents: int, n_features: int):
        super().__init__()
        self.register_buffer("loc", torch.zeros(n_agents, n_features))
        self.register_buffer("scale", torch.ones(n_agents, n_features))
        self.register_buffer("gain", torch.ones(n_agents, n_features))  # 0 for features constant in the fit data
        for k in self._SEEN:  # NaN: nothing seen yet
            self.register_buffer(k, torch.full((n_agents, n_features), float("nan")))

    def fit(self, x: torch.Tensor, floor: torch.Tensor | None = None) -> None:
        """x: (T, A, F) samples; `floor` (F,): the smallest scale of a feature that varies (scale_floor)."""
        loc, std = x.mean(0), x.std(0)
        varies = std > 1e-6 * torch.clamp(loc.abs(), min=1.0)
        self.loc.copy_(loc)
        scale = std if floor is None else torch.maximum(std, floor.to(std.dtype))
        self.scale.copy_(torch.where(varies, scale, torch.ones_like(std)))
        self.gain.copy_(varies.to(self.gain.dtype))

    def see(self, x: torch.Tensor) -> None:
        """Widen the range of inputs seen in training by x (..., A, F): every observation a
        learner's updates use, not the warm-up that only fits the statistics."""
        x = x.reshape(-1, *self.loc.shape)
        torch.fmin(self.seen_lo, x.amin(0), out=self.seen_lo)  # fmin/fmax: NaN (nothing seen) gives way
        torch.fmax(self.seen_hi, x.amax(0), out=self.seen_hi)

    def _load_from_state_dict(self, state_dict, prefix, *args, **kwargs):
        # Models saved before the seen range was recorded load with it unknown (NaN).
        for k in self._SEEN:
            state_dict.setdefault(prefix + k, torch.full_like(self.loc, float("nan")))
        super()._load_from_state_dict(state_dict, prefix, *args, **kwargs)

    def z(self, x: torch.Tensor, rows: slice = slice(None)) -> torch.Tensor:
        """Standard scores before clipping (0 for features constant in the fit data); `rows`: the
        agents x covers (e.g. one seed's of several trained together)."""
        return (x - self.loc[rows]) / self.scale[rows] * self.gain[rows]

    def forward(self, x, rows: slice = slice(None)):
        return torch.clamp(self.z(x, rows), -self.CLIP, self.CLIP)

    def arrays(self, rows: slice = slice(None)) -> tuple:
        """(loc, scale, gain, seen_lo, seen_hi) of `rows` as numpy arrays (agents, features):
        `Controller.input_normalizer`."""
        return tuple(getattr(self, k)[rows].numpy() for k in ("loc", "scale", "gain", *self._SEEN))


class ValueNorm(nn.Module):
    """Running mean and variance of the value targets, per value head (buffers, saved with the model):
    the critic learns (G - mean) / std and its output is mapped back for GAE (MAPPO's ValueNorm).
    The statistics are over every target seen so far (Welford), so they change less as training
    goes on. `enabled=False` is the identity."""

    def __init__(self, n_values: int, enabled: bool = True):
        super().__init__()
        self.enabled = enabled
        self.register_buffer("count", torch.zeros(()))
        self.register_buffer("mean", torch.zeros(n_values))
        self.register_buffer("m2", torch.zeros(n_values))

    @property
    def std(self) -> torch.Tensor:
        if self.count < 2:
            return torch.ones_like(self.mean)
        return torch.clamp((self.m2 / (self.count - 1)).sqrt(), min=1e-6)

    def update(self, x: torch.Tensor) -> None:
        """x: (T, V) targets in reward units."""
        if not self.enabled:
            return
        n, mean = x.shape[0], x.mean(0)
        m2 = ((x - mean) ** 2).sum(0)
        total = self.count + n
        delta = mean - self.mean
        self.m2 += m2 + delta ** 2 * self.count * n / total
        self.mean += delta * n / total
        self.count.fill_(total)

    def normalize(self, x: torch.Tensor) -> torch.Tensor:
        return (x - self.mean) / self.std if self.enabled else x

    def denormalize(self, x: torch.Tensor) -> torch.Tensor:
        return x * self.std + self.mean if self.enabled else x


def agent_mlp(n_in: int, n_out: int, n_agents: int, hidden: tuple[int, ...], share: bool = False) -> MultiAgentMLP:
    """Each agent's MLP on its own input; `share`: one set of parameters for every agent."""
    return MultiAgentMLP(n_in, n_out, n_agents, centralized=False, share_params=share, depth=len(hidden),
                         num_cells=list(hidden), activation_class=nn.ReLU)


def house_mlp(n_in: int, n_out: int, hidden: tuple[int, ...], activation=nn.ReLU) -> nn.Sequential:
    """One MLP applied to every house's own input (..., A, n_in) -> (..., A, n_out), for any number
    of houses A: the shared networks of large districts, fed a sample of a district's houses."""
    layers, width = [], n_in
    for h in hidden:
        layers += [nn.Linear(width, h), activation()]
        width = h
    return nn.Sequential(*layers, nn.Linear(width, n_out))


def tanh_actor(n_obs: int, n_act: int, n_agents: int | None, hidden: tuple[int, ...], low: torch.Tensor,
               high: torch.Tensor, init_scale: float = 1.0, share: bool = False) -> ProbabilisticActor:
    """Squashed-Gaussian policy per agent on its (normalised) local observation; actions within [low, high].
    `init_scale`: the Gaussian's standard deviation (before the tanh) where the network outputs 0,
    i.e. about its value at initialisation (TorchRL's default 1.0). `share`: one network for every
    agent (each still on its own observation). `n_agents` None: one network for any number of
    agents (`house_mlp`), with low and high (U,), the same for every agent."""
    body = house_mlp(n_obs, 2 * n_act, hidden) if n_agents is None else \
        agent_mlp(n_obs, 2 * n_act, n_agents, hidden, share)
    net = nn.Sequential(body, NormalParamExtractor(scale_mapping=f"biased_softplus_{float(init_scale)}"))
    module = TensorDictModule(net, in_keys=[(GROUP, "observation")], out_keys=[(GROUP, "loc"), (GROUP, "scale")])
    return ProbabilisticActor(module, in_keys=[(GROUP, "loc"), (GROUP, "scale")], out_keys=[(GROUP, "action")],
                              distribution_class=TanhNormal, distribution_kwargs={"low": low, "high": high},
                              return_log_prob=True, log_prob_key=(GROUP, "action_log_prob"))
