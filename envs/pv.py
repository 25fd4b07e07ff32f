"""Per-kW PV profile from the dataset's own weather file (PVWatts v8 through NREL's PySAM).

The Vermont CSVs carry an all-zero `solar_generation`, so the district's PV is generated here,
with the model CityLearn's own autosizing uses, and cached outside the repository.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .cache import cache_dir, cached, file_digest, key
from .district import PVModelConfig


def pv_profile_w_per_kw(epw_path: str | Path, model: PVModelConfig) -> np.ndarray:
    """Hourly AC output of a 1 kW(DC) system, in W per kW, for the EPW's year (8760 values)."""
    epw_path = Path(epw_path)
    name = f"pvwatts8_{key(file_digest(epw_path), model.tilt_deg, model.azimuth_deg, model.dc_ac_ratio)}.npy"
    return cached(cache_dir() / name, lambda: _pvwatts(epw_path, model), read=_read, write=np.save)


def _read(path: Path) -> np.ndarray:
    profile = np.load(path)
    if profile.shape != (8760,) or not np.all(np.isfinite(profile)):
        raise ValueError(f"shape {profile.shape} or non-finite values, expected 8760 hourly values")
    return profile


def _pvwatts(epw_path: Path, model: PVModelConfig) -> np.ndarray:
    import PySAM.Pvwattsv8 as Pvwattsv8

    sam = Pvwattsv8.default("PVWattsNone")
    sam.SystemDesign.system_capacity = 1.0  # kW DC
    sam.SystemDesign.tilt = model.tilt_deg
    sam.SystemDesign.azimuth = model.azimuth_deg
    sam.SystemDesign.dc_ac_ratio = model.dc_ac_ratio
    sam.SolarResource.solar_resource_file = str(epw_path)
    sam.execute()
    return np.asarray(sam.Outputs.ac, dtype=np.float32)  # W for 1 kW(DC) = W/kW
