# Meta-SGD (Li et al. 2017) on top of tensegrity_locomotion_bias.yaml (issue 15, item 4): the
# same tasks, control, policy, inner step on the gait only (mu.bias, raw advantages) and TRPO
# settings, but the inner step size is a learned meta-parameter with one entry per gait number
# (learn_inner_lr: 50 entries, initialised to fast_lr 0.5, the bias preset's step) that the
# outer TRPO step trains with the policy. Why: in the one-step diagnosis (results/
# tensegrity_locomotion/maml/diagnosis/) the best step size differs by incline and entry: a raw
# bias step of 1 gained more at 20-24 deg than 0.5 (+0.40 / +1.52 against +0.25 / +0.70) and
# lost more at 10 deg (-1.08 against -0.57); one number cannot serve both, 50 learned ones can
# lengthen the step along the gait numbers that help uphill and shorten it along the ones that
# break the 10-degree gait. Warm start: scripts/tensegrity_maml.sh with INIT=results/
# tensegrity_locomotion/meta/maml_bias_s0.safetensors (the bias run's meta-policy after 40
# meta-iterations; it has no learned step size, so the step starts at fast_lr). eval_interval
# 20 (the trainer's evaluation costs about 90 s; the table's figure is evaluate_policy's).
# Everything else as tensegrity_locomotion_bias.yaml (every choice commented there).
description: Meta-SGD-TRPO, tensegrity rolling uphill, landing control + gait residual, inner step on the gait (mu.bias) with raw advantages and a learned per-entry step size
algo: maml
family: tensegrity_incline
env_kwargs:
  control: landing
  episode_seconds: 30.0
  task_config:
    incline: {distribution: uniform, low: 0.0, high: 25.0}
    heading: 0.0
    sweep: {incline: [0.0, 5.0, 10.0, 15.0, 20.0, 25.0], heading: 0.0}
policy_class: gait_residual
meta_batch_size: 8
trajs_per_task: 8
horizon: 60
num_iterations: 40
fast_lr: 0.5
inner_params: mu_bias
learn_inner_lr: true
normalize_advantages: false
num_inner_steps: 1
first_order: false
gamma: 0.95
gae_lambda: 1.0
max_kl: 0.05
cg_iters: 10
cg_damping: 1.0e-5
ls_backtrack_ratio: 0.8
ls_max_steps: 15
hidden_sizes: [64, 64]
activation: tanh
init_std: 0.3
seed: 0
eval_interval: 20
eval_num_tasks: 6
eval_trajs_per_task: 8
eval_inner_steps: 3
eval_step_sizes: [0.5]
checkpoint_interval: 10
