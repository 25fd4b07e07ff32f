"""The off-policy learners' replay memory: transitions of S district copies (one per seed trained
together) in tensors allocated once, (S, capacity, ...), each seed sampling its own batch with
its own generator straight into (S, B, ...) tensors."""

from __future__ import annotations

import torch


def house_transitions(data: dict[str, torch.Tensor], hours: int, batch: int,
                      generators: list[torch.Generator]) -> dict[str, torch.Tensor]:
    """`batch` (hour, house) pairs per seed, uniform with replacement over the first `hours` of
    `data`'s fields (S, >= hours, A, ...): each field's value there (S, batch, ...), and "house"
    (S, batch)."""
    n_houses = next(iter(data.values())).shape[2]
    idx = torch.stack([torch.randint(hours * n_houses, (batch,), generator=g) for g in generators])  # (S, B)
    hour, house = idx // n_houses, idx % n_houses
    seed = torch.arange(len(generators))[:, None]
    return {**{k: v[seed, hour, house] for k, v in data.items()}, "house": house}


class Replay:
    """A ring buffer per seed; `fields` maps a name to the shape of one transition's value."""

    def __init__(self, capacity: int, n_seeds: int, fields: dict[str, tuple[int, ...]]):
        self.capacity, self.n_seeds = capacity, n_seeds
        self.data = {k: torch.zeros(n_seeds, capacity, *shape) for k, shape in fields.items()}
        self.size = self.pos = 0

    def add(self, **values: torch.Tensor) -> None:
        """One transition of every seed: each value (S, *shape)."""
        for k, v in values.items():
            self.data[k][:, self.pos] = v
        self.pos = (self.pos + 1) % self.capacity
        self.size = min(self.size + 1, self.capacity)

    def sample(self, batch: int, generators: list[torch.Generator]) -> dict[str, torch.Tensor]:
        """(S, batch, *shape) per field: uniform with replacement over what each seed has stored."""
        idx = torch.stack([torch.randint(self.size, (batch,), generator=g) for g in generators])  # (S, B)
        seed = torch.arange(self.n_seeds)[:, None]
        return {k: v[seed, idx] for k, v in self.data.items()}

    def sample_houses(self, batch: int, generators: list[torch.Generator]) -> dict[str, torch.Tensor]:
        """(S, batch, *shape[1:]) per field, and "house" (S, batch): `batch` (hour, house) pairs per
        seed, uniform with replacement, each field's value of that hour at that house (every field's
        first dimension is the house); for networks shared by every house, whose batch does not grow
        with them."""
        return house_transitions(self.data, self.size, batch, generators)

    def state_dict(self) -> dict:
        return {"size": self.size, "pos": self.pos, "data": {k: v[:, :self.size].clone() for k, v in self.data.items()}}

    def load_state_dict(self, state: dict) -> None:
        self.size, self.pos = int(state["size"]), int(state["pos"])
        for k, v in state["data"].items():
            self.data[k][:, :self.size] = v
