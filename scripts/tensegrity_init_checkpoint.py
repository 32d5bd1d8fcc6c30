"""Write results/tensegrity_locomotion/checkpoints/init_gait_residual.safetensors.

The gait-residual policy of params/experts/tensegrity_locomotion.yaml at initialisation (torch
seed 0): mean action 0 in every state, i.e. the scripted gait under landing control. The table's
``landing_zero`` row and the random-init baseline of adaptation use it.
"""
import sys

import torch

from aedist_ros.learn.checkpoint import save_checkpoint
from aedist_ros.learn.gait_policy import make_policy

KWARGS = {"control": "landing", "episode_seconds": 30.0}

if __name__ == "__main__":
    out = sys.argv[1] if len(sys.argv) > 1 else \
        "results/tensegrity_locomotion/checkpoints/init_gait_residual.safetensors"
    torch.manual_seed(0)
    pol = make_policy("gait_residual", 45, 50, (64, 64), "tanh", 0.3, KWARGS)
    save_checkpoint(out, pol, {"env_kwargs": KWARGS, "trajs_per_task": 12, "gamma": 0.95,
                               "fast_lr": 0.05})
    print(out)
