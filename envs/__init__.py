"""CityLearn districts as PettingZoo environments."""

from .dataset import DatasetError
from .district import DistrictConfig, DistrictConfigError, load_district
from .parallel_env import CENTRAL, OBS_INDEX, OBS_NAMES, ActionError, DistrictParallelEnv, parallel_env
from .reward import RewardConfig
from .vector import DistrictVectorEnv, vector_env


def torchrl_env(**kwargs):
    """District copies as a TorchRL `EnvBase` of batch size [copies] (envs/torchrl_batch.py;
    imported on use: TorchRL is heavy to import)."""
    from .torchrl_batch import DistrictTorchRLEnv

    return DistrictTorchRLEnv(**kwargs)


__all__ = ["ActionError", "CENTRAL", "DatasetError", "DistrictConfig", "DistrictConfigError", "DistrictParallelEnv",
           "DistrictVectorEnv", "OBS_INDEX", "OBS_NAMES", "RewardConfig", "load_district", "parallel_env", "torchrl_env",
           "vector_env"]
