# Per-task experts (oracles) for Ant target velocity, v_goal in [0, 3] m/s. Experts are trained
# on a 0.25 m/s grid (13 tasks); a task off the grid uses the nearest grid expert, which is
# off by at most 0.125 m/s (up to 0.125 reward per step). Heavy: meant for a many-core machine.
description: single-task TRPO experts for ant_velocity on a 0.25 m/s grid
family: ant_velocity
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
  velocity: [0.0, 0.25, 0.5, 0.75, 1.0, 1.25, 1.5, 1.75, 2.0, 2.25, 2.5, 2.75, 3.0]
# sampler workers (processes, this one included; null: every core this process may use)
num_workers: null
