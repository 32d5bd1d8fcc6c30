# ES-MAML (Song et al., ICLR 2020) for tensegrity rolling across uphill inclines (issue 15,
# item 4): the gait_context policy of tensegrity_locomotion_context.yaml meta-trained with the
# step it is adapted with, an ES step, instead of a VPG step. Why ES:
# * Along the line between the two gaits (bias(t) = (1 - t) gait_10 + t gait_24c) the
#   deterministic speed changes basin abruptly (results/tensegrity_locomotion/maml/context/
#   line.json). A VPG step's action noise sees only the local slope there: MAML-TRPO with the
#   VPG context step closed 0.343 [0.193, 0.493] of the gap over 10 adaptation seeds, its warm
#   start 0.314. An ES step perturbs the context itself by +- sigma and sees the next basin:
#   from the same warm start with no meta-training it closed 0.716 [0.654, 0.777] (probe
#   --es, fresh seeds). Meta-training with that step is ES-MAML.
# * The outer step is ES as well (the inner step is not differentiable): no gradient anywhere.
# Inner step (the probe's settings, chosen on seeds 0-9000 among sigma 0.15 / 0.25 x step
# 6e-4 / 1.2e-3 / 2.4e-3, maml/context/probe_es_*.json):
# * inner_params: context; es_sigma: 0.15 (line units: the distance between the gaits is 1);
#   fast_lr: 2.4e-3, the ES step size (return units: returns differ by tens to hundreds);
#   trajs_per_task: 8 mean-action episodes (4 antithetic pairs), one step.
# Outer step:
# * es_outer_params: context and context_basis (51 numbers): the start on the line and the
#   line itself (its direction and length: the length scales both the inner perturbation and
#   the inner step in action units). The rest of the policy stays at the warm start.
# * es_outer_sigma: 0.05 (5 % of the distance between the gaits for the start; the basis'
#   entries are about 0.66 each); one antithetic pair per task, meta_batch_size: 8 (16 jobs of
#   9 episodes per iteration, about 40 core-seconds on the project's machine).
# * es_outer_lr: 0.01, Adam: up to 0.01 per iteration on every entry; 30 iterations move the
#   start by at most 0.3 of the line.
# * es_post_episodes: 1 mean-action episode scores each adapted perturbation (both members of
#   a pair on the same reset seed).
# Warm start (init_checkpoint, as the context preset's): meta/warmstart_context (t = 0.6 on
# the line, the table's control row). Run: PRESET=tensegrity_locomotion_es NAME=es
# INIT=results/tensegrity_locomotion/meta/warmstart_context.safetensors
# bash scripts/tensegrity_maml.sh SEED
description: ES-MAML, tensegrity rolling uphill, landing control, gait residual with a learned 1-d context; an ES inner step on the context, an ES outer step on the context and its basis
algo: es_maml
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
num_iterations: 30
fast_lr: 2.4e-3
inner_params: context
num_inner_steps: 1
es_sigma: 0.15
es_outer_params: [context, context_basis]
es_outer_sigma: 0.05
es_outer_lr: 0.01
es_post_episodes: 1
hidden_sizes: [64, 64]
activation: tanh
init_std: 0.3
seed: 0
eval_interval: 5
eval_num_tasks: 6
eval_trajs_per_task: 1
eval_inner_steps: 1
checkpoint_interval: 5
