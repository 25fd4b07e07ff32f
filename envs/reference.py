"""Reference signals r_k that the district's aggregate net load should follow.

A reference is anything with `values(baseline) -> array (K,)` in kWh per step, computed from
the period's baseline run (y^base, envs/uncontrolled.py). Six are registered: the SPEC's
`constant_mean` and the services the study names as future work (daily levels, peak shaving,
curtailment events, ramps, regulation). Each is a frozen dataclass of its parameters, chosen
by name (`--reference`) with its defaults, or with parameters by the district YAML's
`reference:` key (`{name: event, depth: 0.3}`). Figures of every shape: docs/references.md.

Time of day: step k of a period covers the hours [h, h + dt) of its day, h = (k mod S) * 24/S
for S steps per day, since every period starts at a midnight (CityLearn's row `hour` 1 is the
hour ending 01:00). Fractions are of the baseline: a `depth` of 0.2 is 20 % of y^base_k.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any, Mapping, Protocol, runtime_checkable

import numpy as np

# `BaselineRun` (envs/uncontrolled.py) in the annotations is the run a reference is given: not
# imported, since a district file names its reference and the uncontrolled run reads districts.


@runtime_checkable
class Reference(Protocol):
    def values(self, baseline: BaselineRun) -> np.ndarray:
        """r_k for every step of the period, kWh per step."""


def _number(owner: str, name: str, value, low: float, high: float, *, low_open: bool = False) -> None:
    ok = isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value) \
        and (low < value if low_open else low <= value) and value <= high
    if not ok:
        raise ValueError(f"reference {owner}: {name} must be a number in {'(' if low_open else '['}{low:g}, {high:g}], "
                         f"got {value!r}")


def _whole(owner: str, name: str, value, low: int, high: int) -> None:
    if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= high:
        raise ValueError(f"reference {owner}: {name} must be a whole number in [{low}, {high}], got {value!r}")


def _hours(steps: int, steps_per_day: int) -> np.ndarray:
    """Each step's hour of the day at its start, (K,)."""
    return (np.arange(steps) % steps_per_day) * (24.0 / steps_per_day)


@dataclass(frozen=True, kw_only=True)
class ConstantMeanReference:
    """The SPEC's default: r_k = (1/K) sum_j y_j^base, the mean baseline district load."""

    def values(self, baseline: BaselineRun) -> np.ndarray:
        y = baseline.district_load_kwh
        return np.full_like(y, y.mean())


@dataclass(frozen=True, kw_only=True)
class DailyMeanReference:
    """Constant within each day: the day's mean baseline load (a day-ahead energy schedule);
    a last partial day takes the mean of its own steps."""

    steps_per_day: int = 24

    def __post_init__(self):
        _whole("daily_mean", "steps_per_day", self.steps_per_day, 1, 1440)

    def values(self, baseline: BaselineRun) -> np.ndarray:
        y = baseline.district_load_kwh
        day = np.arange(y.size) // self.steps_per_day
        means = np.bincount(day, weights=y) / np.bincount(day)
        return means[day]


@dataclass(frozen=True, kw_only=True)
class PeakShaveReference:
    """The baseline load with every step above its `quantile` (over the period) capped there."""

    quantile: float = 0.8

    def __post_init__(self):
        _number("peak_shave", "quantile", self.quantile, 0.0, 1.0)

    def values(self, baseline: BaselineRun) -> np.ndarray:
        y = baseline.district_load_kwh
        return np.minimum(y, np.quantile(y, self.quantile))


@dataclass(frozen=True, kw_only=True)
class EventReference:
    """Curtailment events: in the hours [start_hour, end_hour) of the event days the reference is
    the baseline less `depth` of it; elsewhere the baseline itself. The event days are `days`
    (0-based days of the period) if given, else the `n_days` days of highest baseline load (the
    coldest in a heating district, the hottest in a cooling one; ties to the earlier day)."""

    depth: float = 0.2  # fraction of y^base_k shed during an event
    start_hour: float = 17.0
    end_hour: float = 20.0
    n_days: int = 5
    days: tuple[int, ...] | None = None
    steps_per_day: int = 24

    def __post_init__(self):
        _number("event", "depth", self.depth, 0.0, 1.0)
        _number("event", "start_hour", self.start_hour, 0.0, 24.0)
        _number("event", "end_hour", self.end_hour, 0.0, 24.0)
        if self.end_hour <= self.start_hour:
            raise ValueError(f"reference event: end_hour ({self.end_hour:g}) must be after start_hour "
                             f"({self.start_hour:g}) within one day")
        _whole("event", "n_days", self.n_days, 1, 366)
        _whole("event", "steps_per_day", self.steps_per_day, 1, 1440)
        if self.days is not None:
            days = self.days
            if not isinstance(days, (list, tuple)) or not days or any(
                    isinstance(d, bool) or not isinstance(d, int) or not 0 <= d <= 365 for d in days):
                raise ValueError(f"reference event: days must be a non-empty list of day indices in [0, 365], "
                                 f"got {days!r}")
            object.__setattr__(self, "days", tuple(sorted(set(days))))

    def event_days(self, baseline: BaselineRun) -> tuple[int, ...]:
        y = baseline.district_load_kwh
        n_days = -(-y.size // self.steps_per_day)
        if self.days is not None:
            outside = [d for d in self.days if d >= n_days]
            if outside:
                raise ValueError(f"reference event: days {outside} are outside the period's {n_days} days")
            return self.days
        day = np.arange(y.size) // self.steps_per_day
        daily = np.bincount(day, weights=y)
        return tuple(sorted(int(d) for d in np.argsort(-daily, kind="stable")[: self.n_days]))

    def values(self, baseline: BaselineRun) -> np.ndarray:
        y = baseline.district_load_kwh
        hour = _hours(y.size, self.steps_per_day)
        day = np.arange(y.size) // self.steps_per_day
        on = np.isin(day, self.event_days(baseline)) & (hour >= self.start_hour) & (hour < self.end_hour)
        return np.where(on, (1.0 - self.depth) * y, y)


@dataclass(frozen=True, kw_only=True)
class RampReference:
    """A ramping service, every day: from `start_hour` the reference leaves the baseline by a
    ramp that reaches `size` times the period's mean baseline load after `duration_h` hours
    (linearly, the first step already one step up), holds it for `hold_h` hours, then returns
    to the baseline. A negative `size` ramps down."""

    size: float = 0.3  # fraction of mean(y^base); signed
    start_hour: float = 6.0
    duration_h: float = 3.0
    hold_h: float = 3.0
    steps_per_day: int = 24

    def __post_init__(self):
        _number("ramp", "size", self.size, -1.0, 1.0)
        _number("ramp", "start_hour", self.start_hour, 0.0, 24.0)
        _number("ramp", "duration_h", self.duration_h, 0.0, 24.0, low_open=True)
        _number("ramp", "hold_h", self.hold_h, 0.0, 24.0)
        _whole("ramp", "steps_per_day", self.steps_per_day, 1, 1440)
        if self.start_hour + self.duration_h + self.hold_h > 24.0:
            raise ValueError("reference ramp: start_hour + duration_h + hold_h must be at most 24 (one day)")

    def values(self, baseline: BaselineRun) -> np.ndarray:
        y = baseline.district_load_kwh
        dt = 24.0 / self.steps_per_day
        since = _hours(y.size, self.steps_per_day) - self.start_hour + dt  # hours into the ramp at each step's end
        up = np.clip(since / self.duration_h, 0.0, 1.0)
        up[since > self.duration_h + self.hold_h] = 0.0
        up[since <= 0] = 0.0
        return y + self.size * y.mean() * up


@dataclass(frozen=True, kw_only=True)
class RegulationReference:
    """The baseline plus a zero-mean band-limited signal: `components` sinusoids with periods drawn
    log-uniformly in [min_period_h, max_period_h] and uniform phases (seeded), their sum less its
    period mean, scaled so its largest |value| is `amplitude` times the mean baseline load. An
    hourly analogue of a regulation signal (real ones move in seconds; the simulation's step is
    an hour)."""

    amplitude: float = 0.2  # fraction of mean(y^base): the signal's peak
    min_period_h: float = 2.0
    max_period_h: float = 12.0
    components: int = 8
    seed: int = 0
    steps_per_day: int = 24

    def __post_init__(self):
        _number("regulation", "amplitude", self.amplitude, 0.0, 1.0)
        _number("regulation", "min_period_h", self.min_period_h, 0.0, 1e4, low_open=True)
        _number("regulation", "max_period_h", self.max_period_h, 0.0, 1e4, low_open=True)
        if self.max_period_h < self.min_period_h:
            raise ValueError("reference regulation: max_period_h must be at least min_period_h")
        _whole("regulation", "components", self.components, 1, 1000)
        _whole("regulation", "seed", self.seed, 0, 2**32 - 1)
        _whole("regulation", "steps_per_day", self.steps_per_day, 1, 1440)

    def signal(self, steps: int) -> np.ndarray:
        """The unit-peak zero-mean signal, (steps,)."""
        dt_h = 24.0 / self.steps_per_day
        rng = np.random.default_rng(self.seed)
        periods = np.exp(rng.uniform(np.log(self.min_period_h), np.log(self.max_period_h), self.components))
        phases = rng.uniform(0.0, 2 * np.pi, self.components)
        t = np.arange(steps)[:, None] * dt_h
        s = np.sin(2 * np.pi * t / periods + phases).sum(axis=1)
        s -= s.mean()
        peak = np.abs(s).max()
        return s / peak if peak > 0 else s

    def values(self, baseline: BaselineRun) -> np.ndarray:
        y = baseline.district_load_kwh
        return y + self.amplitude * y.mean() * self.signal(y.size)


REFERENCES = {"constant_mean": ConstantMeanReference, "daily_mean": DailyMeanReference,
              "peak_shave": PeakShaveReference, "event": EventReference, "ramp": RampReference,
              "regulation": RegulationReference}


def reference_spec(value: Any, where: str = "reference") -> dict:
    """A reference named with its parameters, `{"name": ..., **params}`, from a name or a mapping
    (the district YAML's `reference:`); one-line ValueError for an unknown name or parameter, or
    a parameter out of its range."""
    if isinstance(value, str):
        value = {"name": value}
    if not isinstance(value, Mapping) or not isinstance(value.get("name"), str):
        raise ValueError(f"{where}: a reference is a name or a mapping with 'name' and its parameters, "
                         f"got {str(value)[:200]!r}")
    name = value["name"]
    if name not in REFERENCES:
        raise ValueError(f"{where}: unknown reference {name[:100]!r} (known: {', '.join(REFERENCES)})")
    params = {k: v for k, v in value.items() if k != "name"}
    known = [f.name for f in dataclasses.fields(REFERENCES[name])]
    unknown = sorted(str(k) for k in params if k not in known)
    if unknown:
        raise ValueError(f"{where}: reference {name} has no parameter(s) {', '.join(unknown)[:200]} "
                         f"(its parameters: {', '.join(known) or 'none'})")
    if isinstance(params.get("days"), list):
        params["days"] = tuple(params["days"])
    try:
        REFERENCES[name](**params)
    except ValueError as err:
        raise ValueError(f"{where}: {err}") from None
    return {"name": name, **params}


def make_reference(spec: str | Mapping | Reference, district=None) -> Reference:
    """The reference `spec` names. A bare name takes the district's `reference:` parameters when
    the district declares that reference, else the class defaults; a class with `steps_per_day`
    takes the district's unless given."""
    if isinstance(spec, Reference) and not isinstance(spec, (str, Mapping)):
        return spec
    spec = reference_spec(spec)
    declared = getattr(district, "reference", None)
    if declared and declared["name"] == spec["name"] and len(spec) == 1:
        spec = dict(declared)
    cls = REFERENCES[spec.pop("name")]
    if district is not None and "steps_per_day" in {f.name for f in dataclasses.fields(cls)}:
        spec.setdefault("steps_per_day", district.steps_per_day)
    return cls(**spec)


def describe(reference: Reference) -> dict:
    """What a run records of its reference: its name and every parameter (defaults included)."""
    name = next((n for n, c in REFERENCES.items() if type(reference) is c), type(reference).__name__)
    params = dataclasses.asdict(reference) if dataclasses.is_dataclass(reference) else {}
    return {"name": name, **{k: list(v) if isinstance(v, tuple) else v for k, v in params.items()}}


def reference_scale(options: dict | None, steps: int) -> np.ndarray:
    """This episode's factor on each hour's r_k, (K,): the reset option `reference_scale` (a
    training randomisation, `agents/training.py` `randomised_reference_options`), else ones."""
    value = (options or {}).get("reference_scale")
    if value is None:
        return np.ones(steps)
    f = np.asarray(value, dtype=float)
    if f.shape != (steps,) or not np.all(np.isfinite(f)) or np.any(f <= 0):
        raise ValueError(f"reference_scale must be positive and finite of shape ({steps},), "
                         f"got shape {f.shape}")
    return f
