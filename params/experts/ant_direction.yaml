# Per-task experts (oracles) for Ant forward/backward (direction +1 / -1), single-task TRPO with
# the reference policy and trust region (cbfinn/maml_rl). Heavy: meant for a many-core machine.
description: single-task TRPO experts for ant_direction (forward and backward)
family: ant_direction
iterations: 500
trajs_per_task: 100   # 20 000 steps per TRPO iteration (20 trajectories left the experts far below MAML)
horizon: 200
env_kwargs: {action_scale: 150.0, frame_skip: 2}   # as the MAML Ant presets
max_kl: 0.01
hidden_sizes: [100, 100]
init_std: 1.0
seed: 0
keep_best: true
eval_trajs: 20
eval_seed: 0
lookup: nearest       # the grid holds both tasks, so every lookup is exact
grid:
  direction: [-1.0, 1.0]
# sampler workers (processes, this one included; null: every core this process may use)
num_workers: null
