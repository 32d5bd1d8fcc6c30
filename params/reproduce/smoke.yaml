# Smoke preset of `reproduce` (aedist_ros/experiments/reproduce.py): the WHOLE pipeline (parts
# 1-3 of the seed paper's section 3 and the beyond-the-paper studies) on the real ant_direction,
# ant_velocity and tensegrity_incline environments with tiny budgets. Its numbers are NOT
# evidence (REPORT.md says so): a few meta-iterations, 40-step Ant / 30-step tensegrity
# episodes, 32x32 policies, and "experts" trained for 1-2 TRPO iterations, i.e. a cheap expert
# proxy (a near-random policy per task) that only exercises the R_expert / D_i code paths.
# Every key is a field of the section dataclasses of reproduce.py (documented there); unknown
# keys are errors.
description: tiny end-to-end check of every part of the reproduction (not evidence)
smoke: true
expected_wall_time: about 35-40 s on the 2-core dev machine while loaded by two MAML trainings (limit 3 minutes)
seeds: [0, 1]
torch_threads: 1

ant:                      # the Ant meta-policy: params/maml/ant_direction.yaml + overrides
  preset: ant_direction
  overrides: {meta_batch_size: 4, trajs_per_task: 4, horizon: 40, num_iterations: 4,
              hidden_sizes: [32, 32], init_std: 0.5, eval_interval: 0, checkpoint_interval: 0}

tensegrity:               # the tensegrity meta-policy (many-task study only)
  preset: main_job
  overrides: {meta_batch_size: 3, trajs_per_task: 2, horizon: 30, num_iterations: 2,
              eval_interval: 0, checkpoint_interval: 0}

experts:                  # cheap expert proxy: 1-2 TRPO iterations per task, exact lookup
  cache: null             # <work>/experts
  families:
    ant_direction: {iterations: 2, trajs_per_task: 4, horizon: 40, hidden_sizes: [32, 32],
                    init_std: 0.5, eval_trajs: 4, lookup: exact}
    ant_velocity: {iterations: 2, trajs_per_task: 4, horizon: 40, hidden_sizes: [32, 32],
                   init_std: 0.5, eval_trajs: 4, lookup: exact}
    tensegrity_incline: {iterations: 1, trajs_per_task: 2, horizon: 30, hidden_sizes: [32, 32],
                         init_std: 0.5, eval_trajs: 2, lookup: exact}

transfer:                 # learning curves with / without transfer
  steps: 3
  trajs_per_task: 4
  step_sizes: [0.1, 0.05]
  horizon: null           # the meta-policy's (40 Ant, 30 tensegrity)
  k_end: null
  ratio_rule: shift

aedist:
  score_on: expert
  source_trajs_per_task: 4
  algorithm1:
    metric_config: {hidden: [32, 16], latent: 8, epochs: 15, patience: 5, min_samples: 16}
    vanilla_num_tasks: 4
    ae_epochs: 2
    max_samples: 2000

guided:
  iterations: null        # = ant.overrides.num_iterations
  algorithm1: {c: 1.0, b: 1.0}

many_tasks:
  enabled: true
  ant_directions: [1.0, -1.0]
  ant_velocities: [0.5, 2.0]
  tensegrity_inclines: [0.0, 15.0, 30.0]
  steps: null             # = transfer.steps
  metrics: [ae, vae, recurrent, rbm]
  metric_configs:
    vae: {hidden: [32, 16], latent: 8, epochs: 10, patience: 5, min_samples: 16}
    recurrent: {hidden: 16, window: 4, stride: 2, epochs: 3, patience: 2, min_samples: 4}
    rbm: {n_hidden: 16, epochs: 5, min_samples: 16}
  bootstrap: 200
  ci: 0.95

incline_study:
  enabled: true
  inclines: [0.0, 15.0, 30.0]
  eval_steps: 1
  trajs_per_task: 2
  horizon: 30
  train_episodes: 3
  eval_episodes: 2
  metric: ae
  metric_config: {}       # = aedist.algorithm1.metric_config
  n_clusters: 2

bags:
  enabled: true
  learner_steps: ends
