"""Where CityLearn datasets are found, and the checks that they hold what a district reads
(the cache of what coordbench derives from them is `envs/cache.py`).

One setting points at a folder that holds CityLearn datasets by name: the `--data-dir` flag
(passed as `data_dir=`) or else the `COORDBENCH_DATA_DIR` environment variable. With neither,
CityLearn downloads the dataset by name into its own cache.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

from .district import DistrictConfig

DATA_DIR_ENV = "COORDBENCH_DATA_DIR"


class DatasetError(FileNotFoundError):
    """A dataset that is missing or incomplete."""


def data_root(data_dir: str | Path | None = None) -> Path | None:
    """The configured datasets folder, or None to let CityLearn download by name."""
    value = data_dir if data_dir is not None else os.environ.get(DATA_DIR_ENV)
    return Path(value).expanduser().resolve() if value else None


def _download(name: str) -> tuple[Path, dict]:
    from citylearn.data import DataSet

    try:
        schema = DataSet().get_schema(name)
    except Exception as e:  # network, unknown name, offline mode
        raise DatasetError(
            f"dataset {name!r} could not be fetched by name ({type(e).__name__}: {str(e).splitlines()[0] if str(e) else ''}); "
            f"set {DATA_DIR_ENV} or --data-dir to a folder that holds {name}/"
        ) from None
    return Path(schema["root_directory"]), schema


def resolve_dataset(district: DistrictConfig, data_dir: str | Path | None = None) -> tuple[Path, dict]:
    """Dataset folder and its parsed schema.json, checked to hold every file the district needs."""
    root = data_root(data_dir)
    how = f"set {DATA_DIR_ENV} or --data-dir to a folder that holds {district.dataset}/, or unset both to download it by name"
    if root is None:
        folder, schema = _download(district.dataset)
    else:
        if Path(district.dataset).name != district.dataset or district.dataset in (".", ".."):
            raise DatasetError(f"dataset {district.dataset[:200]!r} must be a folder name under {root}, not a path")
        folder = root / district.dataset
        schema_path = folder / "schema.json"
        if not schema_path.is_file():
            raise DatasetError(f"dataset {district.dataset!r} not found: no {schema_path}; {how}")
        schema = json.loads(schema_path.read_text())
    known = schema.get("buildings", {})
    for b in district.buildings:
        key = district.building_key(b)
        if key not in known:
            raise DatasetError(
                f"unknown building id {b.id!r} in district {district.name!r}: dataset {district.dataset!r} has no {key!r}"
            )
        entry = known[key]
        needed = [entry["energy_simulation"], entry["weather"]]
        dyn = (entry.get("dynamics") or {}).get("attributes") or {}
        if dyn.get("filename"):
            needed.append(dyn["filename"])
        for name in needed:
            if not (folder / name).is_file():
                raise DatasetError(f"dataset {district.dataset!r} is incomplete: missing {folder / name}; {how}")
    if district.pv_model.source == "pvwatts" and not (folder / district.weather_epw).is_file():  # PVWatts reads it
        raise DatasetError(f"dataset {district.dataset!r} is incomplete: missing {folder / district.weather_epw}; {how}")
    data_step = schema.get("seconds_per_time_step", 3600)
    if district.seconds_per_step != data_step:
        from .district import DistrictConfigError

        raise DistrictConfigError(f"district {district.name!r}: seconds_per_step {district.seconds_per_step} does not "
                                  f"match dataset {district.dataset!r}, whose rows are {data_step} s apart")
    for b in district.buildings:
        entry = known[district.building_key(b)]
        for name in (entry["energy_simulation"], entry["weather"]):
            _check_csv(folder / name, _rows_needed(district))
    return folder, schema


def _rows_needed(district: DistrictConfig) -> int:
    """Rows of a CSV the district's periods read (one past each period's end, CityLearn's window)."""
    per_day = district.steps_per_day
    return max(p.start_step(per_day, district.year) + p.steps(per_day) + 1 for p in district.periods.values())


_CHECKED: dict[tuple[str, int, int, int], None] = {}  # (path, size, mtime, rows) already checked in this process


def _check_csv(path: Path, rows: int) -> None:
    """A dataset CSV long enough for the district, with no missing or non-numeric value in the
    rows it reads: else one line naming the file, column and row (CityLearn would fail later with
    an unrelated message, or read NaN into a simulation)."""
    st = path.stat()
    memo = (str(path), st.st_size, st.st_mtime_ns, rows)
    if memo in _CHECKED:
        return
    import numpy as np
    import pandas as pd

    try:
        frame = pd.read_csv(path, nrows=rows)
    except Exception as err:  # noqa: BLE001 - any unparsable file
        raise DatasetError(f"{path}: unreadable CSV ({type(err).__name__}: {str(err).splitlines()[0]})") from None
    if len(frame) < rows:
        raise DatasetError(f"{path}: {len(frame)} data rows, the district's periods need {rows} (truncated file?)")
    numeric = frame.apply(pd.to_numeric, errors="coerce")
    bad = ~np.isfinite(numeric.to_numpy(dtype=float))
    if bad.any():
        row, col = np.argwhere(bad)[0]
        raise DatasetError(f"{path}: column {frame.columns[col]!r}, data row {row + 1} (line {row + 2}) is "
                           f"{frame.iat[row, col]!r}, not a finite number")
    _CHECKED[memo] = None
