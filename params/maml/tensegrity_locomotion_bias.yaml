# MAML-TRPO for tensegrity rolling across uphill inclines (issue 15, item 4) with the inner step
# on the gait only. Same tasks, control, policy and warm start as tensegrity_locomotion.yaml
# (landing control: one flip per action in the support-face frame; gait-residual policy warm-
# started by scripts/tensegrity_maml.sh from the searched 10-degree gait, whose output weights
# are 0 and std 0.1: the checkpoint's log-std replaces init_std). What differs, and why, from
# the one-step diagnosis (scripts/tensegrity_maml_diagnose.py, results/tensegrity_locomotion/
# maml/diagnosis/: one inner step from that gait, deterministic speed before and after, 2-3
# sampler seeds per cell):
# * inner_params: mu_bias. The inner step moves only the output bias, the 50 gait numbers (the
#   gait search's parameters). On all parameters, mu.weight (64 x 50 noisy entries) takes the
#   step too: at 5 deg every all-parameter step lowered the speed (-0.10 at 0.05 with 8
#   episodes, down to -0.69 at 0.5), the bias-only step at <= 0.2 did not (+0.01 .. +0.08).
# * normalize_advantages: false. With advantages scaled to unit variance per task, one step
#   size cannot serve both ends: the steps that help at 20-24 deg (bias step 1-2: +0.3 .. +0.7)
#   cost 0.3-0.6 at 5 deg. Raw advantages (metres per flip, discounted) have a spread of 0.20
#   at 5 deg and 1.7-3.3 at 15-24 deg, so the same step size moves the gait 8-16 times further
#   on a steep incline than on a gentle one: raw, a bias step of 0.5 changed the 5-deg speed by
#   at most 0.04 and raised 15 / 20 / 24 deg by +0.71 / +0.25 / +0.70 (diagnosis_raw_advantages
#   .json). This also weights the outer TRPO surrogate's tasks by their return spread (the steep
#   ones, where the gap to the experts is); TRPO scales its step to max_kl either way.
# * fast_lr: 0.5 (raw advantages). From the warm start, one raw-advantage bias step of 0.5 changed
#   the speed by +0.04 (0 deg), +0.00 (5), -0.57 (10), +0.71 (15), +0.25 (20), +0.70 (24);
#   0.2: +0.02, -0.01, -1.34, +0.29, +0.07, -0.06; 1: +0.01 (5), -1.08 (10), +0.40 (20), +1.52
#   (24, seeds +0.58 / +2.46); 2: -0.06 (5), -1.16 (10), +0.64 (20), +0.10 (24)
#   (diagnosis_raw_advantages*.json). 10 deg is the warm start's own incline and a knife edge:
#   every bias step tried there, any size, rolled it back. That is left to meta-training: the
#   outer step moves the initial gait (and its std) to where one step helps on average.
# * trajs_per_task: 8. 32 episodes did not make the bias step more reliable in the diagnosis
#   (same mean gains within the seed spread), at four times the sampling.
# Everything else as tensegrity_locomotion.yaml (commented there).
description: MAML-TRPO, tensegrity rolling uphill, landing control + gait residual, inner step on the gait (mu.bias) with raw advantages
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
eval_interval: 10
eval_num_tasks: 6
eval_trajs_per_task: 8
eval_inner_steps: 3
eval_step_sizes: [0.5]
checkpoint_interval: 10
