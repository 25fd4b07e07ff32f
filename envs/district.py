"""Districts as data: the typed config a district YAML file is read into.

A district names a CityLearn dataset, the buildings taken from it (in agent order), their
battery and PV sizes, the comfort band and the train/test periods. Everything that varies
between studies lives in the YAML file; the defaults live here.
"""

from __future__ import annotations

import dataclasses
import datetime as _dt
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import yaml

DISTRICTS_DIR = Path(__file__).parent / "districts"
# Upper bounds on one house's devices: beyond them a value is a typo (kWh, kW, m2), not a house.
MAX_SIZE = {"floor_area_m2": 10_000.0, "battery_kwh": 1_000.0, "battery_kw": 1_000.0, "pv_kw": 1_000.0}


class DistrictConfigError(ValueError):
    """A district file that cannot be read into a valid `DistrictConfig`."""


@dataclass(frozen=True, kw_only=True)
class BuildingConfig:
    """One house: dataset id and the sizes of its controllable devices."""

    id: str
    floor_area_m2: float
    battery_kwh: float  # usable capacity
    battery_kw: float  # nominal (dis)charge power; the SPEC uses 1C, battery_kw = battery_kwh
    pv_kw: float  # DC nameplate of the rooftop PV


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
# a positive action heats, a negative one cools). One mode per district: a heating season or a
# cooling season.
HVAC_MODES = ("heating", "cooling")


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
    # its cooling side (CityLearn's sign). The dataset's `hvac_mode` column must allow it.
    hvac_mode: str = "heating"

    @property
    def n_buildings(self) -> int:
        return len(self.buildings)

    @property
    def hvac_sign(self) -> int:
        """+1 in a heating district, -1 in a cooling one: the sign of the hvac action in CityLearn."""
        return 1 if self.hvac_mode == "heating" else -1

    @property
    def hvac_bounds(self) -> tuple[float, float]:
        """The hvac action's range: [0, 1] heating, [-1, 0] cooling."""
        return (0.0, 1.0) if self.hvac_mode == "heating" else (-1.0, 0.0)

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

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self) | {"periods": {k: dataclasses.asdict(v) for k, v in self.periods.items()}}


def _build(cls, data: Any, where: str):
    if not isinstance(data, Mapping):
        raise DistrictConfigError(f"{where}: expected a mapping, got {type(data).__name__}")
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = set(data) - names
    if unknown:
        raise DistrictConfigError(f"{where}: unknown key(s) {sorted(unknown)} (allowed: {sorted(names)})")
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
        b = dict(b) if isinstance(b, Mapping) else b
        if isinstance(b, dict) and "id" in b:
            b["id"] = str(b["id"])
        building = _build(BuildingConfig, b, f"{source}: buildings[{i}]")
        for attr in ("floor_area_m2", "battery_kwh", "battery_kw", "pv_kw"):
            value = getattr(building, attr)
            # bool is an int to Python: `battery_kwh: true` would read as a 1 kWh battery
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0 <= value <= MAX_SIZE[attr]:
                raise DistrictConfigError(f"{source}: buildings[{i}].{attr} must be a number in [0, "
                                          f"{MAX_SIZE[attr]:g}], got {value!r}")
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
        period = _build(PeriodConfig, p, f"{source}: periods.{name}")
        try:
            period.start_step()
        except (ValueError, AttributeError):
            raise DistrictConfigError(f"{source}: periods.{name}.start must be 'MM-DD', got {period.start!r}") from None
        if isinstance(period.days, bool) or not isinstance(period.days, int) or period.days < 1:
            raise DistrictConfigError(f"{source}: periods.{name}.days must be an integer >= 1")
        periods[name] = period
    data["buildings"] = tuple(buildings)
    data["periods"] = periods
    if "pv_model" in data:
        data["pv_model"] = _build(PVModelConfig, data["pv_model"], f"{source}: pv_model")
        if data["pv_model"].source not in PV_SOURCES:
            raise DistrictConfigError(f"{source}: pv_model.source must be one of {', '.join(PV_SOURCES)}, "
                                      f"got {data['pv_model'].source!r}")
    if "hvac_mode" in data and data["hvac_mode"] not in HVAC_MODES:
        raise DistrictConfigError(f"{source}: hvac_mode must be one of {', '.join(HVAC_MODES)}, "
                                  f"got {data['hvac_mode']!r}")
    if "comfort_band_c" in data:
        band = data["comfort_band_c"]
        if not (isinstance(band, (list, tuple)) and len(band) == 2
                and all(isinstance(x, (int, float)) and not isinstance(x, bool) and -50 <= x <= 60 for x in band)
                and band[0] < band[1]):
            raise DistrictConfigError(f"{source}: comfort_band_c must be [low, high] in degC, finite, within "
                                      f"[-50, 60], with low < high; got {band!r}")
        data["comfort_band_c"] = (float(band[0]), float(band[1]))
    district = _build(DistrictConfig, data, source)
    for attr in ("name", "dataset", "building_key_template", "weather_epw"):
        value = getattr(district, attr)
        if not isinstance(value, str) or not value.strip():
            raise DistrictConfigError(f"{source}: {attr} must be a non-empty string, got {value!r}")
    if "{id}" not in district.building_key_template:
        raise DistrictConfigError(f"{source}: building_key_template must contain '{{id}}'")
    if isinstance(district.year, bool) or not isinstance(district.year, int) or not 1900 <= district.year <= 2100:
        raise DistrictConfigError(f"{source}: year must be an integer in [1900, 2100], got {district.year!r}")
    for attr in ("pre_roll_h", "citylearn_seed", "seconds_per_step"):
        value = getattr(district, attr)
        if isinstance(value, bool) or not isinstance(value, int) or value < 0:
            raise DistrictConfigError(f"{source}: {attr} must be an integer >= 0, got {value!r}")
    if district.citylearn_seed > 2**32 - 1:  # CityLearn seeds numpy's RandomState with it
        raise DistrictConfigError(f"{source}: citylearn_seed must be at most 2**32 - 1, got {district.citylearn_seed}")
    if district.seconds_per_step <= 0 or 86400 % district.seconds_per_step:
        raise DistrictConfigError(f"{source}: seconds_per_step must divide a day, got {district.seconds_per_step}")
    for name, period in district.periods.items():
        if period.start_step(district.steps_per_day, district.year) < district.pre_roll_h:
            raise DistrictConfigError(
                f"{source}: period {name!r} starts before its {district.pre_roll_h} h pre-roll can run"
            )
    return district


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
    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError as e:
        first = str(e).splitlines()[0] if str(e) else type(e).__name__
        raise DistrictConfigError(f"{path}: not valid YAML ({first})") from None
    return district_from_dict(data, source=str(path))
