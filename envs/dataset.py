"""Where CityLearn datasets are found, and the cache for what coordbench derives from them.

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
CACHE_DIR_ENV = "COORDBENCH_CACHE_DIR"


class DatasetError(FileNotFoundError):
    """A dataset that is missing or incomplete."""


def data_root(data_dir: str | Path | None = None) -> Path | None:
    """The configured datasets folder, or None to let CityLearn download by name."""
    value = data_dir if data_dir is not None else os.environ.get(DATA_DIR_ENV)
    return Path(value).expanduser().resolve() if value else None


def cache_dir() -> Path:
    """Cache for derived data (PV profiles, heat-pump sizes, baseline runs); never in the repo."""
    base = os.environ.get(CACHE_DIR_ENV) or os.path.join(
        os.environ.get("XDG_CACHE_HOME", os.path.expanduser("~/.cache")), "coordbench"
    )
    path = Path(base)
    path.mkdir(parents=True, exist_ok=True)
    return path


def atomic_write(path: Path, write) -> None:
    """Write a cache file through `write(tmp_path)` then rename it into place, so a reader
    never sees a half-written file."""
    tmp = path.with_name(f".{path.stem}.tmp{path.suffix}")
    write(tmp)
    tmp.replace(path)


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
    if not (folder / district.weather_epw).is_file():
        raise DatasetError(f"dataset {district.dataset!r} is incomplete: missing {folder / district.weather_epw}; {how}")
    return folder, schema
