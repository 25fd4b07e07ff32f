"""First-order thermal models per building, identified by least squares on train-period data.

    T_{k+1} = a T_k + b T_out_k + c E_k + d

T in degC (CityLearn's LSTM indoor temperature), T_out the outdoor temperature of hour k, and
E_k = P u_k the heat pump's electric energy over hour k in kWh, signed as its action (P its
nominal electric power in kW; u in [0, 1] heating, in [-1, 0] cooling, so E_k < 0 removes heat
and c > 0 in either season; the electric energy drawn is |E_k|). In a district that does both,
each side has its own device and gain: c E_k where E_k > 0 (heating), c_cool E_k where E_k < 0,
both fitted where a house's record used both sides for `MIN_SIDE_HOURS` hours or more (else one
gain serves both). The model is what the MPC predicts with; CityLearn's LSTM is the
plant, so the fit quality per building is part of every MPC result.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

MIN_SIDE_HOURS = 24  # hours a side must run in a house's record for its own gain to be fitted


@dataclass(frozen=True, kw_only=True)
class ThermalData:
    """An identification record for N buildings over K hours."""

    temp_c: np.ndarray  # (K+1, N): temp_c[k] is the temperature before the action of hour k
    t_out_c: np.ndarray  # (K,)
    hvac_kwh: np.ndarray  # (K, N): commanded electric energy P u_k, signed (< 0 cooling)

    def __post_init__(self):
        k = self.t_out_c.shape[0]
        if self.temp_c.shape[0] != k + 1 or self.hvac_kwh.shape[0] != k or self.temp_c.shape[1] != self.hvac_kwh.shape[1]:
            raise ValueError(f"inconsistent identification data: temp {self.temp_c.shape}, t_out {self.t_out_c.shape}, "
                             f"hvac {self.hvac_kwh.shape}")

    @property
    def n_buildings(self) -> int:
        return self.temp_c.shape[1]


@dataclass(frozen=True, kw_only=True)
class ThermalModel:
    """Per-building coefficients, each of shape (N,)."""

    a: np.ndarray  # 1/h decay: dimensionless, per step
    b: np.ndarray  # outdoor coupling, K/K
    c: np.ndarray  # heat-pump gain, K per kWh electric (signed energy: > 0 heats, < 0 cools)
    d: np.ndarray  # offset, K
    # the cooling side's gain where it has its own device (`both`): K per kWh of signed energy < 0
    c_cool: np.ndarray | None = None

    @property
    def cool_gain(self) -> np.ndarray:
        """The gain on cooling (negative) energy: `c_cool`, or `c` where one gain serves both."""
        return self.c if self.c_cool is None else self.c_cool

    def step(self, temp_c: np.ndarray, t_out_c, hvac_kwh: np.ndarray) -> np.ndarray:
        if self.c_cool is None:
            return self.a * temp_c + self.b * t_out_c + self.c * hvac_kwh + self.d
        e = np.asarray(hvac_kwh, dtype=float)
        return self.a * temp_c + self.b * t_out_c + self.c * np.maximum(e, 0.0) + self.c_cool * np.minimum(e, 0.0) + self.d

    def to_dict(self) -> dict:
        return {k: np.asarray(v).tolist() for k, v in asdict(self).items() if v is not None}

    @classmethod
    def from_dict(cls, d: dict) -> "ThermalModel":
        return cls(**{k: np.asarray(d[k], dtype=float) for k in ("a", "b", "c", "d", "c_cool") if k in d})

    def save(self, path: str | Path) -> None:
        Path(path).write_text(json.dumps(self.to_dict(), indent=2))

    @classmethod
    def load(cls, path: str | Path) -> "ThermalModel":
        return cls.from_dict(json.loads(Path(path).read_text()))


def fit(data: ThermalData, both: bool = False) -> ThermalModel:
    """Ordinary least squares per building on (T_k, T_out_k, E_k, 1) -> T_{k+1}; with `both`, on
    (T_k, T_out_k, E_k+, E_k-, 1) for a house whose record has both sides (`MIN_SIDE_HOURS`)."""
    coefs = []
    for i in range(data.n_buildings):
        e = data.hvac_kwh[:, i]
        split = both and min(np.count_nonzero(e > 0), np.count_nonzero(e < 0)) >= MIN_SIDE_HOURS
        energy = [np.maximum(e, 0.0), np.minimum(e, 0.0)] if split else [e]
        x = np.column_stack([data.temp_c[:-1, i], data.t_out_c, *energy, np.ones_like(data.t_out_c)])
        theta, *_ = np.linalg.lstsq(x, data.temp_c[1:, i], rcond=None)
        coefs.append(theta if split else np.insert(theta, 3, theta[2]))  # (a, b, c, c_cool, d)
    a, b, c, c_cool, d = np.asarray(coefs).T
    return ThermalModel(a=a, b=b, c=c, d=d, c_cool=c_cool if both else None)


def rmse_ahead(model: ThermalModel, data: ThermalData, horizon: int) -> np.ndarray:
    """Per-building RMSE (K) of the `horizon`-step-ahead prediction from every start hour, driven
    by the recorded inputs (open loop from the measured temperature at the start)."""
    k = data.t_out_c.shape[0]
    starts = np.arange(k - horizon + 1)
    if starts.size == 0:
        raise ValueError(f"{k} hours of data are too few for a {horizon}-step-ahead error")
    temp = data.temp_c[starts]  # (S, N)
    for j in range(horizon):
        temp = model.step(temp, data.t_out_c[starts + j, None], data.hvac_kwh[starts + j])
    return np.sqrt(np.mean((temp - data.temp_c[starts + horizon]) ** 2, axis=0))


def fit_table(model: ThermalModel, data: ThermalData, horizon: int, period: str) -> list[dict]:
    """Per building: the coefficients and the 1-step and `horizon`-step RMSE (K) on `data`."""
    r1, rh = rmse_ahead(model, data, 1), rmse_ahead(model, data, horizon)
    return [{"building": i, **{k: float(np.asarray(v)[i]) for k, v in asdict(model).items() if v is not None},
             f"rmse_1_{period}_k": float(r1[i]), f"rmse_{horizon}_{period}_k": float(rh[i])} for i in range(model.a.size)]
