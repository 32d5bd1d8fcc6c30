# Session-sized report preset of `reproduce` (aedist_ros/experiments/reproduce.py): every part
# of the full preset (params/reproduce/full.yaml) with the budgets cut so that the whole report
# finishes in about 2 h on the 2-core dev machine when the long trainings run beside it
# (scripts/reproduce_report.sh runs them on the second core). What is cut, against `full`:
#   - seed 2's Ant meta-policy trains for 60 meta-iterations (seeds 0 and 1 come from the
#     ant_direction_mb10 evidence checkpoints, ~150 / ~260 iterations);
#   - the Algorithm 1 runs (guided_ae, aedist_guided_maml, mutual) train 50 meta-iterations;
#   - the tensegrity meta-policies train 30 iterations of 10 tasks x 5 trajectories, and the
#     tensegrity experts 100 TRPO iterations of 10 trajectories (full: 300 x 20);
#   - the many-task curves have 10 fine-tuning steps of 10 trajectories per task (full: 20 x 20).
# The Ant experts are the full ones (params/experts/ant_*.yaml, 500 x 100 trajectories) and the
# Ant tables (parts 1-2) keep the full preset's 20-step, 20-trajectory curves.
# Every key is a field of the section dataclasses of reproduce.py (documented there); unknown
# keys are errors.
description: session-sized reproduction of the seed paper's section 3 and the beyond-the-paper studies (reduced budgets, see the preset header)
smoke: false
expected_wall_time: about 2 h on the 2-core dev machine with scripts/reproduce_report.sh (two Ant checkpoints given, the long trainings on the second core)
seeds: [0, 1, 2]
torch_threads: 1

ant:                      # ant_direction_mb10: the reference MAML-TRPO settings, 10-task meta-batch
  preset: ant_direction_mb10
  overrides: {num_iterations: 60, eval_interval: 0, checkpoint_interval: 10}

tensegrity:
  preset: tensegrity_incline
  overrides: {num_iterations: 30, meta_batch_size: 10, trajs_per_task: 5, eval_interval: 0,
              checkpoint_interval: 10}

experts:
  cache: null             # <work>/experts, or --experts DIR
  families:
    ant_direction: {}     # the full Ant experts (500 TRPO iterations x 100 trajectories)
    ant_velocity: {}
    tensegrity_incline:   # reduced: 100 iterations x 10 trajectories, a 5-degree grid
      iterations: 100
      trajs_per_task: 10
      eval_trajs: 10
      grid: {incline: [-20.0, -15.0, -10.0, -5.0, 0.0, 5.0, 10.0, 15.0, 20.0, 25.0, 30.0],
             heading: [0.0]}

transfer:                 # the Ant tables' curves (parts 1-2)
  steps: 20
  trajs_per_task: 20
  step_sizes: [0.1, 0.05]
  horizon: null           # 200, the meta-policies' horizon
  k_end: 3
  ratio_rule: shift

aedist:
  score_on: expert
  source_trajs_per_task: 10
  algorithm1:
    metric_config: {epochs: 100, patience: 10}
    vanilla_num_tasks: 20
    ae_epochs: 5
    max_samples: 20000

guided:
  iterations: 50
  algorithm1: {c: 1.0, b: 1.0}

many_tasks:
  enabled: true
  ant_directions: [1.0, -1.0]
  ant_velocities: [0.0, 0.5, 1.0]
  tensegrity_inclines: [-20.0, -15.0, -10.0, -5.0, 0.0, 5.0, 10.0, 15.0, 20.0, 25.0, 30.0]
  steps: 10               # 16 targets: 5 Ant, 11 tensegrity
  trajs_per_task: 10
  metrics: [ae, vae, recurrent, rbm]
  metric_configs:         # as in the full preset
    vae: {epochs: 80, patience: 10}
    recurrent: {epochs: 25, window: 8, stride: 4, patience: 5}
    rbm: {epochs: 30}
  bootstrap: 2000
  ci: 0.95

incline_study:
  enabled: true
  inclines: [0.0, 5.0, 10.0, 15.0, 20.0, 25.0, 30.0]
  eval_steps: 1
  trajs_per_task: 10
  horizon: null           # the tensegrity experts' (200)
  train_episodes: 16
  eval_episodes: 8
  metric: ae
  metric_config: {epochs: 80, patience: 10}
  n_clusters: 3

bags:
  enabled: true
  learner_steps: ends
  trajs_per_batch: 5
