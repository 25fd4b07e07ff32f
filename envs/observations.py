"""The layout of the district's observation and state arrays, and their assembly from one hour's
step fields (envs/simulation.py `STEP_FIELDS`, each (E, N)) and the features every house shares.

A building agent's observation (float32, `OBS_NAMES`): its own indoor temperature after the
previous action [degC], SOC [0-1], net load and PV of the previous hour [kWh], then the shared
features: this hour's outdoor temperature and the dataset's three forecasts of it [degC], hour and
day-type sin/cos, the district reference r_k [kWh] and `hvac_mode` (+1 heating, -1 cooling). The
district state (float32, `state_names(N)`): each building's `STATE_BUILDING_NAMES`, then the
shared features and the district net load [kWh].

With the env option `observe_loop` (the `setpoint` hvac meaning only) both end with the setpoint
loop's state, `LOOP_NAME`: the load curve's x each house's loop holds (envs/hvac.py, `DistrictCore.loop_x`,
unsigned, in [0, 1]), the observation one value (its own house's), the state one per building after
the district net load. Appended, so every other feature keeps its index (`OBS_INDEX`) and the
district state its building-major block.
"""

from __future__ import annotations

import numpy as np

OBS_NAMES = (
    "indoor_temp_c",  # LSTM indoor temperature after the previous action, degC
    "soc",  # battery state of charge, fraction of capacity
    "net_load_kwh",  # own net grid import over the previous hour, kWh
    "pv_kwh",  # own PV generation over the previous hour, kWh
    "outdoor_temp_c",  # this hour, degC
    "outdoor_temp_forecast_1_c",  # the dataset's three outdoor-temperature forecasts
    "outdoor_temp_forecast_2_c",
    "outdoor_temp_forecast_3_c",
    "hour_sin", "hour_cos",  # hour label h (hour ending at h), period 24
    "day_sin", "day_cos",  # CityLearn day_type 1..7 (Mon..Sun), 8 = holiday
    "reference_kwh",  # district reference r_k for this hour, kWh
    "hvac_mode",  # +1: the heat pump heats (hvac >= 0), -1: it cools (hvac <= 0); the district's season
)
OBS_INDEX = {name: i for i, name in enumerate(OBS_NAMES)}
LOCAL_NAMES = OBS_NAMES[:4]  # each house's own, from the step fields
SHARED_NAMES = OBS_NAMES[4:]  # every house's alike
STATE_BUILDING_NAMES = ("indoor_temp_c", "soc", "net_load_kwh", "pv_kwh", "hvac_kwh")
STATE_SHARED_NAMES = SHARED_NAMES + ("district_load_kwh",)
# The setpoint loop's state (option `observe_loop`): the load curve's x the house's loop holds, the
# x it applied in the hour just simulated and starts the next hour from (0.5 at reset), unsigned.
LOOP_NAME = "setpoint_loop_x"


def observation_names(observe_loop: bool = False) -> tuple[str, ...]:
    """The names of a building agent's observation: `OBS_NAMES`, then `LOOP_NAME` with `observe_loop`."""
    return OBS_NAMES + ((LOOP_NAME,) if observe_loop else ())


def state_names(n_buildings: int, observe_loop: bool = False) -> tuple[str, ...]:
    """The names of `state()`'s entries, in order: each building's `STATE_BUILDING_NAMES`
    (building-major), then `STATE_SHARED_NAMES`, then with `observe_loop` each building's `LOOP_NAME`."""
    loop = (LOOP_NAME,) * n_buildings if observe_loop else ()
    return STATE_BUILDING_NAMES * n_buildings + STATE_SHARED_NAMES + loop


def state_size(n_buildings: int, observe_loop: bool = False) -> int:
    return len(state_names(n_buildings, observe_loop))


def observation_array(last: dict[str, np.ndarray], shared: np.ndarray, loop_x: np.ndarray | None = None) -> np.ndarray:
    """Every building agent's observation (E, N, O) from the step fields (E, N) and each copy's
    shared features (E, len(SHARED_NAMES)): `OBS_NAMES`, then `loop_x` (E, N) where given."""
    local = np.stack([last[name] for name in LOCAL_NAMES], axis=-1)
    shared = np.broadcast_to(shared[:, None], (*local.shape[:2], len(SHARED_NAMES)))
    parts = [local, shared] + ([] if loop_x is None else [np.asarray(loop_x)[..., None]])
    return np.concatenate(parts, axis=-1).astype(np.float32)


def state_array(last: dict[str, np.ndarray], shared: np.ndarray, loop_x: np.ndarray | None = None) -> np.ndarray:
    """The district state of every copy (E, `state_size(N)`), with `loop_x` (E, N) at its end where given."""
    copies = shared.shape[0]
    per_building = np.stack([last[name] for name in STATE_BUILDING_NAMES], axis=-1).reshape(copies, -1)
    load = last["net_load_kwh"].sum(axis=1)[:, None]
    parts = [per_building, shared, load] + ([] if loop_x is None else [np.asarray(loop_x)])
    return np.concatenate(parts, axis=1).astype(np.float32)
