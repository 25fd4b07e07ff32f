"""Build the real CityLearn simulation of a district over one period (pre-roll included).

CityLearn indexing that the rest of coordbench relies on (each checked in tests/):
- An episode of N time steps applies N-1 actions, so the window ends one step after the
  period's last hour: actions are applied at steps `start .. start + pre_roll + K - 1`.
- CityLearn's `time_step` counts from the window's start (0 = first pre-roll hour), and its
  series are cut to the window. Everything it simulates for the action applied at time step
  t (loads, SOC, and the LSTM's indoor temperature) is stored at index t of the building's
  series; the indoor-temperature *observation* CityLearn returns is still the dataset's.
"""

from __future__ import annotations

import contextlib
import copy
import json
import os
import types
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .cache import cache_dir, cached, folder_fingerprint, key
from .dataset import DatasetError, resolve_dataset
from .district import DistrictConfig, DistrictConfigError
from .hvac import hvac_device
from .pv import pv_profile_w_per_kw
from .threads import torch_threads

_HVAC_DEVICES = ("heating_device", "cooling_device", "dhw_device")


@dataclass(frozen=True, kw_only=True)
class Window:
    """A simulated window in dataset steps (hours from 1 Jan 00:00)."""

    start: int  # first simulated step (pre-roll start)
    period_start: int  # first step of the period proper
    steps: int  # K, steps in the period

    @property
    def pre_roll(self) -> int:
        return self.period_start - self.start

    @property
    def end(self) -> int:
        """CityLearn's inclusive simulation_end_time_step."""
        return self.period_start + self.steps


def window(district: DistrictConfig, period: str) -> Window:
    p = district.period(period)
    start = p.start_step(district.steps_per_day, district.year)
    return Window(start=start - district.pre_roll_h, period_start=start, steps=p.steps(district.steps_per_day))


@contextlib.contextmanager
def _offline_env():
    """CityLearn in offline mode while it builds: the dataset is passed as a schema dict with its
    folder, so it never needs the network. The caller's environment is restored afterwards."""
    before = os.environ.get("CITYLEARN_OFFLINE")
    os.environ["CITYLEARN_OFFLINE"] = "1"
    try:
        yield
    finally:
        if before is None:
            del os.environ["CITYLEARN_OFFLINE"]
        else:
            os.environ["CITYLEARN_OFFLINE"] = before


def _schema(district: DistrictConfig, folder: Path, raw: dict, start: int, end: int, hvac_sizes: dict | None) -> dict:
    schema = copy.deepcopy({k: v for k, v in raw.items() if k != "buildings"})
    schema.update(
        root_directory=str(folder),
        central_agent=False,
        random_seed=district.citylearn_seed,
        simulation_start_time_step=start,
        simulation_end_time_step=end,
        episode_time_steps=None,
        rolling_episode_split=False,
        random_episode_split=False,
        seconds_per_time_step=district.seconds_per_step,
    )
    buildings = {}
    for b in district.buildings:
        key = district.building_key(b)
        entry = copy.deepcopy(raw["buildings"][key])
        entry["include"] = True
        # The study controls heat pump and battery only; some Vermont houses would otherwise
        # expose a DHW-tank action too. An inactive tank is idle, as in the baseline.
        entry["inactive_actions"] = sorted(set(entry.get("inactive_actions") or []) | {"dhw_storage"})
        entry["pv"] = {"type": "citylearn.energy_model.PV", "autosize": False, "attributes": {"nominal_power": b.pv_kw}}
        entry["electrical_storage"] = {
            "type": "citylearn.energy_model.Battery",
            "autosize": False,
            "attributes": {"capacity": b.battery_kwh, "nominal_power": b.battery_kw},
        }
        if hvac_sizes is not None:
            for dev in _HVAC_DEVICES:
                if entry.get(dev):
                    entry[dev] = {**entry[dev], "autosize": False, "attributes": {
                        **(entry[dev].get("attributes") or {}), "nominal_power": hvac_sizes[key][dev]}}
        buildings[key] = entry
    schema["buildings"] = buildings
    return schema


def _hvac_sizes(district: DistrictConfig, folder: Path, raw: dict) -> dict[str, dict[str, float]]:
    """Heat-pump (and DHW heater) nominal power per building, in kW, sized once.

    CityLearn autosizes to the coldest hour of whatever window it simulates, so sizing each
    period separately would give each period a different machine. Here CityLearn's own
    autosizing runs once over the span of all the district's periods and is cached.
    """
    wins = [window(district, p) for p in district.periods]
    start, end = min(w.start for w in wins), max(w.end for w in wins)
    import citylearn

    k = key(citylearn.__version__, district.citylearn_seed, start, end,
            [(district.building_key(b), {d: raw["buildings"][district.building_key(b)].get(d) for d in _HVAC_DEVICES})
             for b in district.buildings], folder_fingerprint(district, folder, raw))

    def compute():
        from citylearn.citylearn import CityLearnEnv

        with _offline_env(), torch_threads(1):
            env = CityLearnEnv(_schema(district, folder, raw, start, end, hvac_sizes=None))
        return {b.name: {dev: float(getattr(b, dev).nominal_power) for dev in _HVAC_DEVICES
                         if getattr(b, dev) is not None} for b in env.buildings}

    return cached(cache_dir() / f"hvac_sizes_{k}.json", compute, read=lambda p: json.loads(p.read_text()),
                  write=lambda p, v: p.write_text(json.dumps(v, indent=1)))


def make_citylearn_env(district: DistrictConfig, period: str, data_dir: str | Path | None = None,
                       shortcuts: bool = True):
    """The CityLearnEnv of `district` over `period` (with its pre-roll), PV profile injected.
    `shortcuts`: see `install_shortcuts`. Step it inside `envs.threads.torch_threads(1)` (as
    `step_state` and the ParallelEnv do): the torch thread count is the caller's."""
    from citylearn.citylearn import CityLearnEnv

    folder, raw = resolve_dataset(district, data_dir)
    win = window(district, period)
    sizes = _hvac_sizes(district, folder, raw)
    with _offline_env(), torch_threads(1):
        env = CityLearnEnv(_schema(district, folder, raw, win.start, win.end, sizes))
    _set_pv(env, district, folder, win, period)
    _check_hvac_mode(env, district, period)
    if shortcuts:
        install_shortcuts(env)
    return env, win


def epw_year(path: Path) -> int:
    """The year of an EPW weather file's first hourly record (line 9); a file that is not an EPW
    is a one-line `DatasetError` naming `weather_epw`."""
    try:
        with open(path) as f:
            for _ in range(8):
                f.readline()
            return int(f.readline().split(",")[0])
    except (ValueError, OSError) as err:  # UnicodeDecodeError is a ValueError
        raise DatasetError(f"weather_epw {path}: not an EPW weather file (its line 9, the first hourly record, "
                           f"does not start with a year: {type(err).__name__})") from None


def _set_pv(env, district: DistrictConfig, folder: Path, win, period: str) -> None:
    """Each house's PV generation per kW (CityLearn's arrays are cut to the simulated window),
    from `district.pv_model.source`."""
    source = district.pv_model.source
    epw = folder / district.weather_epw
    if epw.is_file() and epw_year(epw) != district.year:
        raise DistrictConfigError(f"district {district.name!r}: year {district.year}, but {epw.name} holds "
                                  f"{epw_year(epw)}; set `year` to the dataset's")
    if source == "pvwatts":
        profile = pv_profile_w_per_kw(epw, district.pv_model)
        if win.end >= len(profile):
            raise ValueError(f"period {period!r} of {district.name!r} runs past the end of the weather year")
    for b in env.buildings:
        b.pv.generation_mode = "per_kw"
        series = b.energy_simulation.solar_generation
        if source == "pvwatts":
            b.energy_simulation.solar_generation = profile[win.start: win.end + 1].copy()
        elif source == "none":
            b.energy_simulation.solar_generation = np.zeros_like(series)
        elif b.pv.nominal_power > 0 and not np.any(series):
            raise DistrictConfigError(f"district {district.name!r}: pv_model.source is 'dataset', but {b.name}'s "
                                      f"solar_generation is zero in every hour of {period!r}; use 'pvwatts' or 'none'")


# CityLearn's `hvac_mode` codes (a dataset column): 0 off, 1 cooling, 2 heating, 3 both.
_MODE_CODES = {"heating": (2, 3), "cooling": (1, 3), "both": (3,)}


def _check_hvac_mode(env, district: DistrictConfig, period: str) -> None:
    """Refuse a district whose season the dataset does not allow in some hour: CityLearn would
    silently ignore the hvac action there. Also refuse a house without the season's device."""
    mode = district.hvac_mode
    for b in env.buildings:
        codes = np.asarray(b.energy_simulation.hvac_mode)
        bad = np.flatnonzero(~np.isin(codes, _MODE_CODES[mode]))
        if bad.size:
            raise DistrictConfigError(f"district {district.name!r}, period {period!r}: hvac_mode is {mode!r}, but "
                                      f"{b.name}'s dataset hvac_mode is {int(codes[bad[0]])} at window step "
                                      f"{int(bad[0])} (CityLearn: 1 cooling, 2 heating, 3 both, 0 off)")
        for side in district.hvac_sides:
            device = hvac_device(b, side)
            if device is None or not device.nominal_power > 0:
                raise DistrictConfigError(f"district {district.name!r}: hvac_mode is {mode!r}, but {b.name} has no "
                                          f"{side} device")


# -- bit-identical shortcuts through CityLearn 3.0.2 (tested against the unpatched env) --------

def install_shortcuts(env) -> None:
    """Changes to how CityLearn steps, each giving the same numbers:
    - each LSTM building computes only the observations its model reads when it updates its input
      history, instead of all ~70 (`include_all`);
    - the houses' LSTMs run as one block-diagonal `torch.lstm` call per step, after every house
      has applied its actions (a house's temperature feeds nothing else in that step), each
      house keeping its own output layer;
    - a thermal storage that is empty and asked for nothing (every cooling and heating tank
      here has no capacity, and the DHW tank's action is inactive) is not stepped: CityLearn's
      charge of 0 kWh would write the zeros already there;
    - CityLearn's action-feedback record of the battery (requested against limited action and
      clip reasons, arrays nothing in the simulation reads) is not kept: coordbench's traces
      hold the actions applied and what the battery did.
    Pair with `step_state`, which skips CityLearn's reward and final observations."""
    for b in env.buildings:
        for storage in ("cooling_storage", "heating_storage", "dhw_storage"):
            if getattr(b, storage, None) is not None:
                setattr(b, f"update_{storage}", _skip_when_idle(b, storage))
        ops = b._ops_service
        ops._record_storage_action_feedback = _no_feedback
        ops._record_storage_post_apply_feedback = _no_feedback
    lstm = [b for b in env.buildings if hasattr(b, "_update_dynamics_input") and getattr(b, "dynamics", None) is not None]
    for b in lstm:
        b._coordbench_input_names = _dynamics_observation_names(b)
        b._update_dynamics_input = types.MethodType(_update_own_dynamics_input, b)
    shapes = {(b.dynamics.num_layers, b.dynamics.hidden_size, b.dynamics.input_size, b.dynamics.lookback) for b in lstm}
    if len(lstm) > 1 and len(shapes) == 1:
        batch = _LSTMBatch(lstm)
        for b in lstm:
            b.update_indoor_dry_bulb_temperature = batch.defer(b)
        runtime = env._runtime_service
        update_variables = runtime.update_variables

        def flush_then_update_variables():
            batch.flush()
            return update_variables()

        runtime.update_variables = flush_then_update_variables


def block_lstm(buildings):
    """The LSTMs of `buildings` as one block-diagonal module (see `_LSTMBatch`)."""
    return _LSTMBatch(list(buildings))._combined()


def _no_feedback(*args) -> None:
    return None


def _skip_when_idle(building, name: str):
    """`building.update_<name>` that does nothing when asked for 0 kWh with the store empty (the
    SOC now and an hour ago is 0, nothing charged yet), which is exactly what CityLearn's own
    update does then."""
    update = getattr(type(building), f"update_{name}").__get__(building)
    storage = getattr(building, name)

    def update_storage(action: float):
        t = building.time_step
        if action == 0.0 and storage.soc[t] == 0.0 and (t == 0 or storage.soc[t - 1] == 0.0) \
                and storage.energy_balance[t] == 0.0:
            return
        update(action)
    return update_storage


class _LSTMBatch:
    """Every house's LSTM as one module with block-diagonal weights (rebuilt whenever a house's
    model reloads its weights, at each episode reset)."""

    def __init__(self, buildings):
        self.buildings = buildings
        self.pending: list = []
        self._module, self._version = None, None

    def defer(self, building):
        def update_indoor_dry_bulb_temperature():
            self.pending.append(building)
        return update_indoor_dry_bulb_temperature

    def _weights_version(self):
        return tuple(id(b.dynamics.l_lstm.weight_ih_l0) for b in self.buildings) + tuple(
            b.dynamics.l_lstm.weight_ih_l0._version for b in self.buildings)

    def _combined(self):
        import torch

        version = self._weights_version()
        if self._module is not None and version == self._version:
            return self._module
        d0 = self.buildings[0].dynamics
        n, h, i, layers = len(self.buildings), d0.hidden_size, d0.input_size, d0.num_layers
        with torch.random.fork_rng(devices=[]):  # its random initial weights must not move the caller's RNG
            module = torch.nn.LSTM(input_size=n * i, hidden_size=n * h, num_layers=layers, batch_first=True)
        with torch.no_grad():
            for name, param in module.named_parameters():
                param.zero_()
                for k, b in enumerate(self.buildings):
                    own = getattr(b.dynamics.l_lstm, name)
                    width = own.shape[1] if own.dim() == 2 else 0  # inputs of this layer per house
                    for gate in range(4):  # PyTorch's gate blocks: input, forget, cell, output
                        rows = slice(gate * n * h + k * h, gate * n * h + (k + 1) * h)
                        src = own[gate * h:(gate + 1) * h]
                        if own.dim() == 2:
                            param[rows, k * width:(k + 1) * width] = src
                        else:
                            param[rows] = src
        self._module, self._version = module, version
        return module

    def flush(self) -> None:
        if not self.pending:
            return
        import torch

        if len(self.pending) != len(self.buildings):  # some houses still in their look-back: one by one
            for b in self.pending:
                type(b).update_indoor_dry_bulb_temperature(b)
            self.pending = []
            return
        module = self._combined()
        x = torch.cat([torch.tensor(b.get_dynamics_input().T)[None] for b in self.buildings], dim=-1)
        h0 = torch.cat([b.dynamics._hidden_state[0].data for b in self.buildings], dim=-1)
        c0 = torch.cat([b.dynamics._hidden_state[1].data for b in self.buildings], dim=-1)
        # With autograd on, as CityLearn calls its LSTMs: under no_grad torch picks another CPU
        # kernel whose results differ in the last bit.
        out, (hn, cn) = module(x.float(), (h0, c0))
        hs = self.buildings[0].dynamics.hidden_size
        for k, b in enumerate(self.buildings):
            d = b.dynamics
            own = slice(k * hs, (k + 1) * hs)
            norm = d.l_linear(d.dropout(out[:, -1, own].contiguous()))  # contiguous, as its own LSTM gives it
            d._hidden_state = (hn[:, :, own], cn[:, :, own])
            ix = d.input_observation_names.index("indoor_dry_bulb_temperature")
            d._model_input[ix][-1] = norm.item()
            low, high = d.input_normalization_minimum[ix], d.input_normalization_maximum[ix]
            b.energy_simulation.indoor_dry_bulb_temperature[b.time_step] = (norm * (high - low) + low).item()
        self.pending = []


def _dynamics_observation_names(building) -> list[str]:
    """The observations the LSTM's inputs come from: periodic inputs (`hour_sin`, `hour_cos`)
    are computed from their base observation (`hour`)."""
    periodic = building.get_periodic_observation_metadata()
    names = []
    for name in building.dynamics.input_observation_names:
        base = name[:-4] if name.endswith(("_sin", "_cos")) and name[:-4] in periodic else name
        if base not in names:
            names.append(base)
    return names


def _update_own_dynamics_input(self) -> None:
    """Append this step's normalised inputs to the LSTM's history (its look-back plus one)."""
    obs = self.observations(include_all=True, normalize=False, periodic_normalization=True,
                            observation_names=self._coordbench_input_names)
    d = self.dynamics
    d._model_input = [history[-d.lookback:] + [(obs[name] - low) / (high - low)]
                      for history, name, low, high in zip(d._model_input, d.input_observation_names,
                                                          d.input_normalization_minimum, d.input_normalization_maximum)]


def step_state(env, actions, shortcuts: bool = True) -> None:
    """Advance the simulation by one step. With `shortcuts`, through CityLearn's own
    `step_without_feedback`: the same state, without CityLearn's reward (coordbench computes
    its own) and final observations (coordbench reads the buildings' series). Autograd stays on
    whatever the caller's mode: under `torch.no_grad()` (as TorchRL's collectors reset) PyTorch
    runs CityLearn's LSTMs on its inference path, which rounds differently (by 2e-6 K, measured)."""
    import torch

    with torch_threads(1), torch.enable_grad():
        if shortcuts:
            env._runtime_service.step_without_feedback(actions)
        else:
            env.step(actions)


STEP_FIELDS = ("net_load_kwh", "indoor_temp_c", "hvac_kwh", "battery_kwh", "soc", "pv_kwh")


def read_step(buildings, t: int) -> dict[str, np.ndarray]:
    """What CityLearn simulated for the action applied at step t, one value per building.

    Units: kWh over the step for loads (net load is grid import, negative when exporting;
    `battery_kwh` is positive when charging), degC for the LSTM's indoor temperature, SOC as a
    fraction of capacity, PV as generated energy (>= 0).
    """
    return {
        "net_load_kwh": np.array([b.net_electricity_consumption[t] for b in buildings]),
        "indoor_temp_c": np.array([b.energy_simulation.indoor_dry_bulb_temperature[t] for b in buildings]),
        "hvac_kwh": np.array([b.heating_electricity_consumption[t] + b.cooling_electricity_consumption[t]
                              for b in buildings]),
        "battery_kwh": np.array([b.electrical_storage_electricity_consumption[t] for b in buildings]),
        "soc": np.array([b.electrical_storage.soc[t] for b in buildings]),
        "pv_kwh": np.array([-b.solar_generation[t] for b in buildings]),
    }
