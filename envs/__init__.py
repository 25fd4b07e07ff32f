"""CityLearn districts as PettingZoo environments."""

from .dataset import DatasetError
from .district import DistrictConfig, DistrictConfigError, load_district
from .parallel_env import CENTRAL, OBS_INDEX, OBS_NAMES, ActionError, DistrictParallelEnv, parallel_env
from .reward import RewardConfig

__all__ = ["ActionError", "CENTRAL", "DatasetError", "DistrictConfig", "DistrictConfigError", "DistrictParallelEnv",
           "OBS_INDEX", "OBS_NAMES", "RewardConfig", "load_district", "parallel_env"]
