# Per-task experts (oracles) for the 6-bar tensegrity on inclines in [-30, 30] degrees. Experts
# are trained on the 10-degree sweep grid of params/tasks/tensegrity.yaml (7 tasks); a task off
# the grid uses the nearest grid expert (at most 5 degrees off). Heading is fixed at 0 (it does
# not change the dynamics). Heavy: meant for a many-core machine.
description: single-task TRPO experts for tensegrity_incline on a 10 degree grid
family: tensegrity_incline
iterations: 300
trajs_per_task: 20
horizon: 200
max_kl: 0.01
hidden_sizes: [100, 100]
init_std: 1.0
seed: 0
keep_best: true
eval_trajs: 20
eval_seed: 0
lookup: nearest
grid:
  incline: [-30.0, -20.0, -10.0, 0.0, 10.0, 20.0, 30.0]
  heading: [0.0]
# sampler workers (processes, this one included; null: every core this process may use)
num_workers: null
