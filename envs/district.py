"""Districts as data: the typed config a district YAML file is read into.

A district names a CityLearn dataset, the buildings taken from it (in agent order), their
battery and PV sizes, the comfort band and the train/test periods. Everything that varies
between studies lives in the YAML file; the defaults live here.
"""

from __future__ import annotations

import dataclasses
import datetime as _dt
import math
from dataclasses import dataclass, field
from pathlib import Path, PurePosixPath, PureWindowsPath
from typing import Any, Mapping

import yaml

from coordbench.text import shown

DISTRICTS_DIR = Path(__file__).parent / "districts"
# Upper bounds on one house's devices: beyond them a value is a typo (kWh, kW, m2), not a house.
MAX_SIZE = {"floor_area_m2": 10_000.0, "battery_kwh": 1_000.0, "battery_kw": 1_000.0, "pv_kw": 1_000.0}
# Device sizes of a house that leaves them out, from its floor area A [m2] (docs/districts.md):
# - PV: the SPEC's linear rule, 1.15 kW at 82.2 m2 to 8.05 kW at 306.7 m2, clipped at 0 below and
#   rounded to 0.01 kW (which gives every vermont25 house its written `pv_kw` exactly);
# - battery: the least-squares line of battery_kwh on floor area over vermont25's 25 houses
#   (14.605 kWh + 0.000249 kWh/m2 * A, r = 0.004: nearly flat), its coefficients rounded, the size
#   rounded to 0.1 kWh; nominal power = capacity (the SPEC's 1C).
PV_RULE = ((82.2, 1.15), (306.7, 8.05))  # (m2, kW) at the two ends of the line
BATTERY_RULE = (14.6, 0.00025)  # kWh, kWh per m2
# The physical range of each PVWatts field (PySAM's own constraints; a DC/AC ratio over 3 is a typo).
PV_RANGES = {"tilt_deg": (0.0, 90.0), "azimuth_deg": (0.0, 360.0), "dc_ac_ratio": (0.0, 3.0)}
# Bounds on parsing a district file: its size, and its YAML nodes with every alias expanded (a
# shipped district has a few hundred), so an anchor bomb (billion laughs) is refused, not built.
MAX_FILE_BYTES = 1 << 20
MAX_YAML_NODES = 100_000
MAX_NAME = 100  # characters of a district or period name: they become file names (cache entries)
MAX_MESSAGE = 1000  # characters of a DistrictConfigError; a value it quotes is cut far shorter (`shown`)
class DistrictConfigError(ValueError):
    """A district file that cannot be read into a valid `DistrictConfig` (one line, bounded)."""

    def __init__(self, message: str = "", *args):
        if isinstance(message, str):
            message = message.replace("\r", " ").replace("\n", " ")
            if len(message) > MAX_MESSAGE:
                message = message[:MAX_MESSAGE] + "..."
        super().__init__(message, *args)


@dataclass(frozen=True, kw_only=True)
class BuildingConfig:
    """One house: dataset id and the sizes of its controllable devices."""

    id: str
    floor_area_m2: float
    battery_kwh: float  # usable capacity
    battery_kw: float  # nominal (dis)charge power; the SPEC uses 1C, battery_kw = battery_kwh
    pv_kw: float  # DC nameplate of the rooftop PV
    # This house's comfort band [low, high] degC (its occupants' preference); None: the district's
    comfort_band_c: tuple[float, float] | None = None


@dataclass(frozen=True, kw_only=True)
class PeriodConfig:
    """A simulated window: `days` whole days from `start` ("MM-DD" of the dataset's year)."""

    start: str
    days: int

    def start_step(self, steps_per_day: int = 24, year: int = 2018) -> int:
        """Index of the period's first step in the dataset (row 1 of a CSV is step 0), for series
        that start on 1 January of `year` (in a leap year, March falls a day later)."""
        month, day = (int(x) for x in self.start.split("-"))
        offset = _dt.date(year, month, day) - _dt.date(year, 1, 1)
        return offset.days * steps_per_day

    def steps(self, steps_per_day: int = 24) -> int:
        return self.days * steps_per_day


PV_SOURCES = ("pvwatts", "dataset", "none")
# What the heat pump does over the district's periods (CityLearn's `cooling_or_heating_device`:
# a positive action heats, a negative one cools). One mode per district: a heating season, a
# cooling season, or both sides (hour by hour, by the action's sign).
HVAC_MODES = ("heating", "cooling", "both")


@dataclass(frozen=True, kw_only=True)
class PVModelConfig:
    """Where each house's PV generation comes from, per kW of its `pv_kw`:
    - "pvwatts" (default): PVWatts v8 on the dataset's weather.epw, with this system (PySAM
      defaults for everything else); the Vermont CSVs' own `solar_generation` is zero;
    - "dataset": the building CSVs' own `solar_generation` column (W per kW, as CityLearn reads it);
    - "none": no PV generation."""

    source: str = "pvwatts"
    tilt_deg: float = 30.0
    azimuth_deg: float = 180.0
    dc_ac_ratio: float = 1.15


@dataclass(frozen=True, kw_only=True)
class DistrictConfig:
    """A district: which houses, how they are equipped, and which periods are simulated."""

    name: str
    dataset: str
    buildings: tuple[BuildingConfig, ...]
    periods: Mapping[str, PeriodConfig]
    comfort_band_c: tuple[float, float] = (20.0, 24.0)
    # Hours simulated before each period so CityLearn's LSTM (13-step look-back) has a history.
    pre_roll_h: int = 24
    # CityLearn file naming: building key in schema.json and its CSV/PTH stem.
    building_key_template: str = "resstock-amy2018-2021-release-1-{id}"
    weather_epw: str = "weather.epw"
    # Seeds CityLearn's device parameters (efficiencies, losses); fixed per district so that
    # every controller and seed sees the same physical district.
    citylearn_seed: int = 112208
    pv_model: PVModelConfig = field(default_factory=PVModelConfig)
    seconds_per_step: int = 3600
    # The calendar year of the dataset's series, which start on 1 January of it: where "MM-DD"
    # falls (leap years) and the weather file's year (checked when the env is built).
    year: int = 2018
    # "heating": hvac actions in [0, 1] drive the heat pump's heating side; "cooling": in [-1, 0],
    # its cooling side; "both": in [-1, 1], positive heats and negative cools (CityLearn's sign),
    # for climates whose days need both (California). The dataset's `hvac_mode` column must allow
    # it in every hour. Not "both" by default: the SPEC's study is a heating season in [0, 1].
    hvac_mode: str = "heating"
    # The site's outdoor design temperatures, degC (ASHRAE's 99.6 % heating and 0.4 % cooling
    # dry-bulb: exceeded in all but 0.4 % of the year's hours): where the RBC's feed-forward reaches
    # its gain. The defaults are the SPEC's (Vermont's 2018 weather: -21.7 and 33.3 degC).
    heating_design_c: float = -20.0
    cooling_design_c: float = 32.0
    # The reference this district's runs follow by default, with its parameters
    # (envs/reference.py: `{"name": ..., **params}`); None: the SPEC's constant_mean.
    reference: Mapping[str, Any] | None = None
    # The load-curve calibration (envs/calibrate.py) reads the first `calibration_days` days of the
    # train period; None: all of it. Set by a run's `train_days`, so no fitted input sees later days.
    calibration_days: int | None = None

    @property
    def n_buildings(self) -> int:
        return len(self.buildings)

    @property
    def hvac_sign(self) -> int:
        """+1 in a heating district, -1 in a cooling one (the sign of the hvac action in
        CityLearn), 0 in one that does both."""
        return {"heating": 1, "cooling": -1, "both": 0}[self.hvac_mode]

    @property
    def hvac_sides(self) -> tuple[str, ...]:
        """The heat pump's sides the hvac action drives: ("heating",), ("cooling",) or both."""
        return ("heating", "cooling") if self.hvac_mode == "both" else (self.hvac_mode,)

    @property
    def hvac_bounds(self) -> tuple[float, float]:
        """The hvac action's range: [0, 1] heating, [-1, 0] cooling, [-1, 1] both."""
        return {"heating": (0.0, 1.0), "cooling": (-1.0, 0.0), "both": (-1.0, 1.0)}[self.hvac_mode]

    def hvac_action_at(self, x):
        """The hvac action at the fraction x in [0, 1] of its range, in the direction of more
        heat (more cooling in a cooling district): x in heating, -x in cooling, 2x - 1 in both
        (so x = 0.5 is the range's middle, which in the `setpoint` meaning is the band's)."""
        return {"heating": 1.0 * x, "cooling": -1.0 * x, "both": 2.0 * x - 1.0}[self.hvac_mode]

    @property
    def steps_per_day(self) -> int:
        return 86400 // self.seconds_per_step

    def building_key(self, building: BuildingConfig) -> str:
        return self.building_key_template.format(id=building.id)

    def period(self, name: str) -> PeriodConfig:
        if name not in self.periods:
            raise DistrictConfigError(
                f"district {self.name!r} has no period {name!r} (has: {', '.join(self.periods)})"
            )
        return self.periods[name]

    @property
    def uniform_band(self) -> bool:
        """Every house has the district's comfort band (no per-building override)."""
        return all(b.comfort_band_c is None or tuple(b.comfort_band_c) == tuple(self.comfort_band_c)
                   for b in self.buildings)

    @property
    def house_bands(self):
        """Each house's comfort band [degC]: the district's `(low, high)` when every house has it,
        else an (N, 2) array, a row per house. Everything that scores or keeps comfort (metrics,
        reward, RBC, MPC, the setpoint meaning) takes either; the tuple keeps a one-band district's
        arithmetic exactly as it was."""
        if self.uniform_band:
            return tuple(self.comfort_band_c)
        import numpy as np

        return np.array([b.comfort_band_c if b.comfort_band_c is not None else self.comfort_band_c
                         for b in self.buildings], dtype=float)

    @property
    def reference_name(self) -> str:
        """The reference a run of this district follows unless told otherwise."""
        return self.reference["name"] if self.reference else "constant_mean"

    def to_dict(self) -> dict[str, Any]:
        """The district as plain data (cache keys, run records); a setting added later is left out
        at its default, so the records and caches of districts without it read as before."""
        out = dataclasses.asdict(self) | {"periods": {k: dataclasses.asdict(v) for k, v in self.periods.items()}}
        if self.calibration_days is None:
            del out["calibration_days"]
        for attr, default in (("heating_design_c", -20.0), ("cooling_design_c", 32.0)):
            if out[attr] == default:
                del out[attr]
        for b in out["buildings"]:
            if b["comfort_band_c"] is None:
                del b["comfort_band_c"]
        if self.reference is None:
            del out["reference"]
        else:
            out["reference"] = {k: list(v) if isinstance(v, tuple) else v for k, v in self.reference.items()}
        return out


def _build(cls, data: Any, where: str):
    if not isinstance(data, Mapping):
        raise DistrictConfigError(f"{where}: expected a mapping, got {type(data).__name__}")
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = set(data) - names
    if unknown:
        raise DistrictConfigError(f"{where}: unknown key(s) {shown(sorted(unknown, key=str))} "
                                  f"(allowed: {sorted(names)})")
    try:
        return cls(**data)
    except TypeError as e:
        raise DistrictConfigError(f"{where}: {e}") from None


def district_from_dict(data: Any, source: str = "<dict>") -> DistrictConfig:
    """Validate a parsed district mapping; every problem is a one-line `DistrictConfigError`."""
    if not isinstance(data, Mapping):
        raise DistrictConfigError(f"{source}: a district file must be a mapping, got {type(data).__name__}")
    data = dict(data)
    for key in ("name", "dataset", "buildings", "periods"):
        if key not in data:
            raise DistrictConfigError(f"{source}: missing required key {key!r}")
    if not isinstance(data["buildings"], list) or not data["buildings"]:
        raise DistrictConfigError(f"{source}: 'buildings' must be a non-empty list")
    buildings = []
    for i, b in enumerate(data["buildings"]):
        where = f"{source}: buildings[{i}]"
        if isinstance(b, Mapping):
            b = dict(b)
            if "id" in b:
                if isinstance(b["id"], bool) or not isinstance(b["id"], (str, int)):
                    raise DistrictConfigError(f"{where}.id must be a string (the dataset's building id), "
                                              f"got {shown(b['id'])}")
                b["id"] = str(b["id"])
            b = _sized_from_floor_area(b, where)
        if isinstance(b, dict) and b.get("comfort_band_c") is not None:
            b["comfort_band_c"] = _checked_band(b["comfort_band_c"], f"{where}.comfort_band_c")
        building = _build(BuildingConfig, b, where)
        for attr in ("floor_area_m2", "battery_kwh", "battery_kw", "pv_kw"):
            value = getattr(building, attr)
            # bool is an int to Python: `battery_kwh: true` would read as a 1 kWh battery
            if not _is_number(value) or not 0 <= value <= MAX_SIZE[attr] or (attr == "floor_area_m2" and value == 0):
                low = "(0" if attr == "floor_area_m2" else "[0"
                raise DistrictConfigError(f"{where}.{attr} must be a number in {low}, "
                                          f"{MAX_SIZE[attr]:g}], got {shown(value)}")
        if building.battery_kwh == 0 or building.battery_kw == 0:
            # coordbench drives a battery in every house (CityLearn refuses a storage action without one)
            raise DistrictConfigError(f"{source}: buildings[{i}] has no battery (battery_kwh and battery_kw must be "
                                      "> 0); houses without one are not supported yet")
        buildings.append(building)
    ids = [b.id for b in buildings]
    if len(set(ids)) != len(ids):
        raise DistrictConfigError(f"{source}: duplicate building ids in 'buildings'")
    if not isinstance(data["periods"], Mapping) or not data["periods"]:
        raise DistrictConfigError(f"{source}: 'periods' must be a non-empty mapping of name -> {{start, days}}")
    periods = {}
    for name, p in data["periods"].items():
        _check_file_name(str(name), f"{source}: period name {shown(name)}")
        period = _build(PeriodConfig, p, f"{source}: periods.{name}")
        try:
            period.start_step()
        except (ValueError, AttributeError, TypeError):
            raise DistrictConfigError(f"{source}: periods.{name}.start must be 'MM-DD', "
                                      f"got {shown(period.start)}") from None
        if isinstance(period.days, bool) or not isinstance(period.days, int) or period.days < 1:
            raise DistrictConfigError(f"{source}: periods.{name}.days must be an integer >= 1")
        periods[name] = period
    data["buildings"] = tuple(buildings)
    data["periods"] = periods
    if "pv_model" in data:
        data["pv_model"] = _checked_pv_model(_build(PVModelConfig, data["pv_model"], f"{source}: pv_model"), source)
    if "hvac_mode" in data and not (isinstance(data["hvac_mode"], str) and data["hvac_mode"] in HVAC_MODES):
        raise DistrictConfigError(f"{source}: hvac_mode must be one of {', '.join(HVAC_MODES)}, "
                                  f"got {shown(data['hvac_mode'])}")
    if data.get("reference") is not None:
        from .reference import reference_spec

        try:
            data["reference"] = reference_spec(data["reference"], f"{source}: reference")
        except ValueError as err:
            raise DistrictConfigError(str(err)) from None
    if "comfort_band_c" in data:
        data["comfort_band_c"] = _checked_band(data["comfort_band_c"], f"{source}: comfort_band_c")
    district = _build(DistrictConfig, data, source)
    for attr in ("name", "dataset", "building_key_template", "weather_epw"):
        value = getattr(district, attr)
        if not isinstance(value, str) or not value.strip():
            raise DistrictConfigError(f"{source}: {attr} must be a non-empty string, got {shown(value)}")
    _check_file_name(district.name, f"{source}: name {shown(district.name)}")
    _check_file_name(district.dataset, f"{source}: dataset {shown(district.dataset)}",
                     "a dataset is a folder name under --data-dir / COORDBENCH_DATA_DIR, or CityLearn's dataset name")
    epw = district.weather_epw
    if PurePosixPath(epw).is_absolute() or PureWindowsPath(epw).is_absolute() or PureWindowsPath(epw).drive \
            or ".." in PureWindowsPath(epw).parts or any(ord(c) < 32 for c in epw):
        raise DistrictConfigError(f"{source}: weather_epw {shown(epw)} must be a file inside the dataset's folder "
                                  "(a relative path without '..')")
    if "{id}" not in district.building_key_template:
        raise DistrictConfigError(f"{source}: building_key_template must contain '{{id}}'")
    try:
        district.building_key_template.format(id="0")
    except (IndexError, KeyError, ValueError, AttributeError, TypeError) as err:
        raise DistrictConfigError(f"{source}: building_key_template {shown(district.building_key_template)} is not a "
                                  f"template of '{{id}}' alone ({type(err).__name__}: {err}); write a literal brace "
                                  "as '{{' or '}}'") from None
    if isinstance(district.year, bool) or not isinstance(district.year, int) or not 1900 <= district.year <= 2100:
        raise DistrictConfigError(f"{source}: year must be an integer in [1900, 2100], got {shown(district.year)}")
    for attr in ("pre_roll_h", "citylearn_seed", "seconds_per_step"):
        value = getattr(district, attr)
        if isinstance(value, bool) or not isinstance(value, int) or value < 0:
            raise DistrictConfigError(f"{source}: {attr} must be an integer >= 0, got {shown(value)}")
    if district.pre_roll_h < 1:  # reset() returns the observation of the pre-roll's last hour
        raise DistrictConfigError(f"{source}: pre_roll_h must be at least 1 (hours simulated before each period; "
                                  f"the first observation is the last of them), got {district.pre_roll_h}")
    if district.citylearn_seed > 2**32 - 1:  # CityLearn seeds numpy's RandomState with it
        raise DistrictConfigError(f"{source}: citylearn_seed must be at most 2**32 - 1, got {district.citylearn_seed}")
    if district.seconds_per_step <= 0 or 86400 % district.seconds_per_step:
        raise DistrictConfigError(f"{source}: seconds_per_step must divide a day, got {district.seconds_per_step}")
    for attr in ("heating_design_c", "cooling_design_c"):
        value = getattr(district, attr)
        if not (_is_number(value) and -60 <= value <= 60):
            raise DistrictConfigError(f"{source}: {attr} must be a number of degC within [-60, 60], got {shown(value)}")
    if not district.heating_design_c < district.cooling_design_c:
        raise DistrictConfigError(f"{source}: heating_design_c ({district.heating_design_c}) must be below "
                                  f"cooling_design_c ({district.cooling_design_c})")
    days = district.calibration_days
    if days is not None and (isinstance(days, bool) or not isinstance(days, int) or not 1 <= days <= (
            district.periods["train"].days if "train" in district.periods else 366)):
        raise DistrictConfigError(f"{source}: calibration_days must be a whole number of days within the train "
                                  f"period, got {shown(days)}")
    for name, period in district.periods.items():
        if period.start_step(district.steps_per_day, district.year) < district.pre_roll_h:
            raise DistrictConfigError(
                f"{source}: period {name!r} starts before its {district.pre_roll_h} h pre-roll can run"
            )
    return district


def _checked_band(band: Any, where: str) -> tuple[float, float]:
    if not (isinstance(band, (list, tuple)) and len(band) == 2
            and all(isinstance(x, (int, float)) and not isinstance(x, bool) and -50 <= x <= 60 for x in band)
            and band[0] < band[1]):
        raise DistrictConfigError(f"{where} must be [low, high] in degC, finite, within [-50, 60], with low < high; "
                                  f"got {shown(band)}")
    return (float(band[0]), float(band[1]))


def _is_number(value: Any) -> bool:
    """A real number, not a bool (an int to Python: `battery_kwh: true` would read as 1)."""
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def pv_kw_from_floor_area(area_m2: float) -> float:
    """The SPEC's PV size [kW DC] of a house of `area_m2`: linear from 1.15 kW at 82.2 m2 to 8.05 kW
    at 306.7 m2, clipped at 0 below, rounded to 0.01 kW (vermont25's sizes, exactly)."""
    (a0, p0), (a1, p1) = PV_RULE
    return round(max(0.0, p0 + (area_m2 - a0) * (p1 - p0) / (a1 - a0)), 2)


def battery_kwh_from_floor_area(area_m2: float) -> float:
    """The battery capacity [kWh] of a house of `area_m2` that leaves it out: vermont25's
    least-squares line of battery_kwh on floor area, rounded to 0.1 kWh."""
    intercept, slope = BATTERY_RULE
    return round(intercept + slope * area_m2, 1)


def _sized_from_floor_area(b: dict, where: str) -> dict:
    """A building entry with the devices it leaves out sized from its `floor_area_m2`: `pv_kw`
    (the SPEC's linear rule) and the battery (`battery_kwh` and `battery_kw`, both or neither)."""
    has_kwh, has_kw = "battery_kwh" in b, "battery_kw" in b
    if has_kwh != has_kw:
        raise DistrictConfigError(f"{where}: give battery_kwh and battery_kw together, or leave both out to size the "
                                  "battery from floor_area_m2")
    if "floor_area_m2" not in b or ("pv_kw" in b and has_kwh):  # nothing to size (a missing key: named below)
        return b
    area = b["floor_area_m2"]
    if not (_is_number(area) and 0 < area <= MAX_SIZE["floor_area_m2"]):
        raise DistrictConfigError(f"{where}.floor_area_m2 must be a number in (0, {MAX_SIZE['floor_area_m2']:g}], "
                                  f"got {shown(area)}")
    if "pv_kw" not in b:
        b["pv_kw"] = pv_kw_from_floor_area(area)
    if not has_kwh:
        b["battery_kwh"] = b["battery_kw"] = battery_kwh_from_floor_area(area)
    return b


def _checked_pv_model(model: PVModelConfig, source: str) -> PVModelConfig:
    """`pv_model` with every field in its range (PVWatts would fail with a traceback, or give
    zero PV for a NaN tilt)."""
    if not (isinstance(model.source, str) and model.source in PV_SOURCES):
        raise DistrictConfigError(f"{source}: pv_model.source must be one of {', '.join(PV_SOURCES)}, "
                                  f"got {shown(model.source)}")
    for attr, (low, high) in PV_RANGES.items():
        value = getattr(model, attr)
        ok = _is_number(value) and math.isfinite(value) and low <= value <= high
        if attr == "dc_ac_ratio":
            ok = ok and value > low
        if not ok:
            bounds = f"(0, {high:g}]" if attr == "dc_ac_ratio" else f"[{low:g}, {high:g}]"
            raise DistrictConfigError(f"{source}: pv_model.{attr} must be a number in {bounds}, got {shown(value)}")
    return model


def _check_file_name(value: str, what: str, hint: str = "") -> None:
    """A name that becomes one file or folder name (cache entries, a dataset's folder): no path
    separator, no control character, not '.' or '..', at most MAX_NAME characters."""
    bad = next((c for c in value if c in "/\\" or ord(c) < 32 or ord(c) == 127), None)
    if bad is not None or value.strip() in (".", "..") or len(value) > MAX_NAME:
        why = (f"holds {bad!r}" if bad is not None else f"is over {MAX_NAME} characters" if len(value) > MAX_NAME
               else "is a path")
        raise DistrictConfigError(f"{what} {why}: it must be a plain name (no '/', '\\', '..' or control "
                                  f"characters){'; ' + hint if hint else ''}")


class _TooBig(Exception):
    pass


def _yaml_children(node) -> list:
    if isinstance(node, yaml.SequenceNode):
        return node.value
    if isinstance(node, yaml.MappingNode):
        return [n for pair in node.value for n in pair]
    return []


def _check_yaml_size(root, limit: int = MAX_YAML_NODES) -> None:
    """Refuse a YAML node graph that is recursive or, with every alias expanded, has more than
    `limit` nodes; counted per distinct node (memoised), so the count is linear in the file."""
    sizes: dict[int, int] = {}
    active = {id(root)}
    stack, totals = [(root, iter(_yaml_children(root)))], [1]
    while stack:
        node, children = stack[-1]
        child = next(children, None)
        if child is None:
            stack.pop()
            active.discard(id(node))
            size = totals.pop()
            sizes[id(node)] = size
            if totals:
                totals[-1] += size
                if totals[-1] > limit:
                    raise _TooBig
            continue
        if id(child) in sizes:
            totals[-1] += sizes[id(child)]
            if totals[-1] > limit:
                raise _TooBig
        elif id(child) in active:
            raise _TooBig  # an alias inside its own anchor: an endless value
        else:
            active.add(id(child))
            stack.append((child, iter(_yaml_children(child))))
            totals.append(1)


def _read_yaml(path: Path) -> Any:
    """A district file's YAML, parsed with bounds: at most MAX_FILE_BYTES, UTF-8, and at most
    MAX_YAML_NODES nodes with its aliases expanded; every failure one line naming the file."""
    try:
        if path.stat().st_size > MAX_FILE_BYTES:
            raise DistrictConfigError(f"{path}: {path.stat().st_size} bytes, over the {MAX_FILE_BYTES} a district "
                                      "file may have")
        text = path.read_bytes().decode("utf-8")
    except UnicodeDecodeError as e:
        raise DistrictConfigError(f"{path}: not UTF-8 text (byte {e.start}: {e.reason}); save the district file "
                                  "as UTF-8") from None
    except OSError as e:
        raise DistrictConfigError(f"{path}: cannot be read ({e.strerror or type(e).__name__})") from None
    loader = yaml.SafeLoader(text)
    try:
        node = loader.get_single_node()
        if node is None:
            return None
        _check_yaml_size(node)
        return loader.construct_document(node)
    except _TooBig:
        raise DistrictConfigError(f"{path}: its YAML expands to more than {MAX_YAML_NODES} values (aliases of "
                                  "aliases, an 'anchor bomb', or a recursive alias); a district needs a few "
                                  "hundred") from None
    except yaml.YAMLError as e:
        first = str(e).splitlines()[0] if str(e) else type(e).__name__
        raise DistrictConfigError(f"{path}: not valid YAML ({first})") from None
    except (ValueError, RecursionError) as e:  # e.g. an integer of more digits than Python converts, deep nesting
        first = str(e).splitlines()[0] if str(e) else type(e).__name__
        raise DistrictConfigError(f"{path}: not valid YAML ({type(e).__name__}: {first})") from None
    finally:
        loader.dispose()


def available_districts() -> list[str]:
    return sorted(p.stem for p in DISTRICTS_DIR.glob("*.yaml"))


def load_district(district: str | Path | DistrictConfig) -> DistrictConfig:
    """A shipped district by name (`vermont25`), or any district YAML file by path."""
    if isinstance(district, DistrictConfig):
        return district
    path = Path(district)
    if path.suffix not in (".yaml", ".yml"):
        path = DISTRICTS_DIR / f"{district}.yaml"
        if not path.is_file():
            raise DistrictConfigError(
                f"unknown district {str(district)!r} (shipped: {', '.join(available_districts())}; or pass a .yaml path)"
            )
    if not path.is_file():
        raise DistrictConfigError(f"district file not found: {path}")
    return district_from_dict(_read_yaml(path), source=str(path))
