# MAML-TRPO for tensegrity rolling across uphill inclines (issue 15, item 4) with a learned
# one-dimensional context as the only thing the inner step moves (CAVIA, Zintgraf et al. 2019,
# with a linear embedding). Same tasks, control, episodes and sampler as
# tensegrity_locomotion_bias.yaml (raw advantages, 8 episodes per task, mean-KL 0.05; every
# choice commented there). What differs, and why:
# * policy_class: gait_context. The gait-residual policy plus `context` (1 number) and
#   `context_basis` (50 x 1): the action mean gains basis * context in every state. The warm
#   start (scripts/tensegrity_maml_warmstart.py --toward) puts it on the line between the two
#   gaits the curriculum found, bias(t) = (1 - t) gait_10 + t gait_24c: the searched 10-degree
#   gait (fast up to 10 deg, rolls back from 15) and the 24-degree gait (slow, holds on every
#   incline up to 24). Along that line the deterministic speed changes basin abruptly
#   (t <= 0.25 rolls fast on gentle inclines, t ~ 0.75-0.8 holds and climbs from 15 to 25 deg;
#   results/tensegrity_locomotion/maml/context/probe_*.json).
# * inner_params: context. The 50-number bias step (tensegrity_locomotion_bias) spreads 8
#   episodes' noise over 50 directions; projected on the line it keeps the signal. From the
#   line's t = 0.6 with no meta-training the projected step closed 0.22 / 0.63 / 0.27 of the gap
#   to the experts (3 sampler seeds, 9 inclines), the unprojected bias step -0.27 / -0.11 /
#   -0.22 (maml/context/probe_t06_t07.json).
# * fast_lr: 0.0681 = 1.5 / |basis|^2 (|basis| = 4.69): the probe's multiplier 3 on the bias
#   preset's step 0.5 projected on the line (the step along the line scales with |basis|^2).
#   Multipliers 1 and 3 closed about the same share from t = 0.5, 0.55 and 0.6 (0.24-0.37 and
#   0.31-0.38, means over 3 seeds), 10 and 30 less; the larger of the two leaves the outer
#   step room to shorten the basis. The warm start's t = 0.6 is the best start the probe
#   measured (t = 0.5 / 0.55 / 0.6 / 0.7), chosen on the table's inclines: the control row
#   (meta/warmstart_context, no meta-training) says what the start alone gives.
# * The outer TRPO step learns the basis (direction and length), the start (context) and the
#   rest of the policy.
description: MAML-TRPO, tensegrity rolling uphill, landing control, gait residual with a learned 1-d context; the inner step moves only the context (CAVIA-style), raw advantages
algo: maml
family: tensegrity_incline
env_kwargs:
  control: landing
  episode_seconds: 30.0
  task_config:
    incline: {distribution: uniform, low: 0.0, high: 25.0}
    heading: 0.0
    sweep: {incline: [0.0, 5.0, 10.0, 15.0, 20.0, 25.0], heading: 0.0}
policy_class: gait_context
meta_batch_size: 8
trajs_per_task: 8
horizon: 60
num_iterations: 40
fast_lr: 0.0681
inner_params: context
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
eval_step_sizes: [0.0681]
checkpoint_interval: 10
