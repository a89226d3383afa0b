"""Optional dependencies: what the core install leaves out, and the error that names the extra to install.

| module | extra | needed by |
|---|---|---|
| stable_baselines3 | `rl` | the RL baselines (`seq2seq-rl`, SAC-MDP) |
| rosbags | `bags` | `seq2seq-dataset convert` from ROS 1 / ROS 2 bags, `examples/sim_to_bag.py` |
| h5py | `hdf5` | `seq2seq-dataset convert` from robomimic-style HDF5 |
| submitit | `cluster` | `seq2seq-exp run --launcher submitit` |

The core (LeRobot, torch, datasets, the Hub client, MuJoCo, gymnasium-robotics, rerun) trains, evaluates,
records and replays without any of them.
"""

from __future__ import annotations

import importlib
from types import ModuleType

DISTRIBUTION = "lerobot_policy_seq2seq"  # the name pip knows this project by
EXTRAS = {"stable_baselines3": "rl", "rosbags": "bags", "h5py": "hdf5", "submitit": "cluster"}


class MissingExtraError(ImportError):
    """An optional dependency is not installed; the message says which extra brings it."""


def import_optional(module: str, purpose: str) -> ModuleType:
    """`import module`, or MissingExtraError naming the extra of EXTRAS that installs it and what needs it."""
    top = module.partition(".")[0]
    if top not in EXTRAS:
        raise ValueError(
            f"{top!r} is not an optional dependency of this project (expected one of {sorted(EXTRAS)})"
        )
    try:
        return importlib.import_module(module)
    except ImportError as err:
        extra = EXTRAS[top]
        raise MissingExtraError(
            f"{purpose} needs {top}, which is not installed: pip install '{DISTRIBUTION}[{extra}]' "
            f"(from a checkout: pip install -e '.[{extra}]')"
        ) from err
