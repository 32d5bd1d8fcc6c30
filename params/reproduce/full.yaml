# Full (report-scale) preset of `reproduce` (aedist_ros/experiments/reproduce.py). Every key is
# a field of the section dataclasses of reproduce.py (documented there); unknown keys are errors.
#
# Meant to be run with the Ant meta-policies of the issue-evidence runs
# (scripts/ant_direction_evidence.sh, preset ant_direction_mb10), one per seed, and the expert
# cache those scripts fill:
#   reproduce --preset full --out results/reproduce_full --work runs/reproduce_full \
#     --experts runs/experts \
#     --checkpoint runs/ant_direction_mb10_s0/checkpoints/best.safetensors \
#     --checkpoint runs/ant_direction_mb10_s1/checkpoints/best.safetensors
# (seed 2 then trains its own Ant meta-policy with the same preset). It takes longer than a
# session on the 2-core dev machine (estimated 12-16 h: the Ant experts ~11 min each, the
# tensegrity experts ~0.5 h each, the third Ant meta-policy ~3 h, the guided MAML runs ~1.2 h
# each, three tensegrity meta-policies, and ~2 h of curves, distances and bags), so run it in
# the background and continue it with `--resume` (same --out and --work): finished parts are
# kept, MAML runs continue from their last checkpoint and experts come from the cache.
# report.json / REPORT.md are rewritten after every part.
description: report-scale reproduction of the seed paper's section 3 and the beyond-the-paper studies
smoke: false
expected_wall_time: 12-16 h on the 2-core dev machine with two Ant checkpoints given (resumable with --resume; a few hours on 16 cores)
seeds: [0, 1, 2]
torch_threads: 1

ant:                      # the reference MAML-TRPO settings (cbfinn/maml_rl: 500 iterations,
  preset: ant_direction_mb10  # 40 trajectories, horizon 200) with a 10-task meta-batch
  overrides: {}

tensegrity:               # 100 iterations of a 10-task meta-batch (the project preset has 300 x 20)
  preset: tensegrity_incline
  overrides: {num_iterations: 100, meta_batch_size: 10}

experts:                  # single-task TRPO experts, params/experts/<family>.yaml
  cache: null             # <work>/experts, or --experts DIR
  families:
    ant_direction: {}
    ant_velocity: {}      # 0.25 m/s grid: every target velocity below is a grid task
    tensegrity_incline:   # 5-degree grid so that every incline below has its own expert
      grid: {incline: [0.0, 5.0, 10.0, 15.0, 20.0, 25.0, 30.0], heading: [0.0]}

transfer:
  steps: 20               # 21-point learning curves (fine-tuning steps)
  trajs_per_task: 20
  step_sizes: [0.1, 0.05]
  horizon: null           # 200, the meta-policies' horizon
  k_end: 3                # asymptotic performance: mean of the last 3 points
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
  iterations: 200         # each Algorithm 1 run and its vanilla baseline (the checkpoint run's
  algorithm1: {c: 1.0, b: 1.0}   # first 200 curve rows when its config is the preset's)

many_tasks:
  enabled: true
  ant_directions: [1.0, -1.0]
  ant_velocities: [0.0, 0.5, 1.0, 1.5, 2.0, 2.5, 3.0]
  tensegrity_inclines: [0.0, 5.0, 10.0, 15.0, 20.0, 25.0, 30.0]    # 16 targets in total
  steps: null             # = transfer.steps
  metrics: [ae, vae, recurrent, rbm]
  metric_configs:         # as in the sanity study (aedist_ros/experiments/sanity.py)
    vae: {epochs: 80, patience: 10}
    recurrent: {epochs: 25, window: 8, stride: 4, patience: 5}
    rbm: {epochs: 30}
  bootstrap: 2000
  ci: 0.95

incline_study:
  enabled: true
  inclines: [0.0, 5.0, 10.0, 15.0, 20.0, 25.0, 30.0]
  eval_steps: 3
  trajs_per_task: 10
  horizon: null           # the tensegrity experts' (200)
  train_episodes: 16
  eval_episodes: 8
  metric: ae
  metric_config: {epochs: 80, patience: 10}
  n_clusters: 3

bags:
  enabled: true
  learner_steps: ends     # step 0 and step K of every learner
  trajs_per_batch: 5      # at most 5 trajectories of each recorded batch (bags of ~0.1-0.5 GB)
