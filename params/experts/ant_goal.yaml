# Per-task experts (oracles) for Ant goal position, goal in [-3, 3]^2 m. Experts are trained on a
# 1 m grid (49 tasks); a task off the grid uses the nearest grid expert (at most 0.5 m off per
# axis, up to 1.0 L1 reward per step). Heavy: meant for a many-core machine.
description: single-task TRPO experts for ant_goal on a 1 m grid
family: ant_goal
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
lookup: nearest
grid:
  goal: {product: [[-3.0, -2.0, -1.0, 0.0, 1.0, 2.0, 3.0], [-3.0, -2.0, -1.0, 0.0, 1.0, 2.0, 3.0]]}
# sampler workers (processes, this one included; null: every core this process may use)
num_workers: null
