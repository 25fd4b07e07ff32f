"""CityLearn districts as PettingZoo environments, in layers (tests/test_imports.py: no cycle).

- CityLearn and the data: `district` (districts as data), `dataset`, `cache`, `pv`, `simulation`
  (the CityLearn env of a period), `fast` (the array simulation), `backends` (who steps the hours);
- the district's rules, in arrays: `hvac` (what the hvac action means), `calibrate` (its design
  loads), `reward`, `uncontrolled` (the uncontrolled run), `reference` (r_k), `observations` (the
  arrays' layout);
- `core`: the array-level district of E copies that the adapters step, knowing no agents;
- the adapters: `parallel_env` (PettingZoo), `vector` (arrays of copies), `torchrl_batch`
  (TorchRL), with `spaces` (their gymnasium boxes).
"""

from .core import ActionError, DistrictCore
from .dataset import DatasetError
from .district import DistrictConfig, DistrictConfigError, load_district
from .observations import OBS_INDEX, OBS_NAMES
from .parallel_env import CENTRAL, DistrictParallelEnv, parallel_env
from .reward import RewardConfig
from .vector import DistrictVectorEnv, vector_env


def torchrl_env(**kwargs):
    """District copies as a TorchRL `EnvBase` of batch size [copies] (envs/torchrl_batch.py;
    imported on use: TorchRL is heavy to import)."""
    from .torchrl_batch import DistrictTorchRLEnv

    return DistrictTorchRLEnv(**kwargs)


__all__ = ["ActionError", "CENTRAL", "DatasetError", "DistrictConfig", "DistrictConfigError", "DistrictCore",
           "DistrictParallelEnv", "DistrictVectorEnv", "OBS_INDEX", "OBS_NAMES", "RewardConfig", "load_district",
           "parallel_env", "torchrl_env", "vector_env"]
