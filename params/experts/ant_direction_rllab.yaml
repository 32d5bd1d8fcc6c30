# Oracles for rllab's Ant forward/backward (family ant_direction_rllab): single-task TRPO per
# direction (+1 / -1) to its plateau. The reference's oracle (cbfinn/maml_rl
# maml_examples/cluster_trpo_ant.py, AntEnvDirecOracle) is one TRPO policy with the direction in
# its observation, batch 200 x 100 = 20 000 steps per iteration, n_itr 2000 (40 M steps); here
# one policy per direction, 1000 iterations each (the same 40 M steps for the pair). The runs
# resume from <cache>/.../<task>.partial.safetensors (scripts/ant_rllab_evidence.sh).
description: single-task TRPO oracles for ant_direction_rllab (forward and backward)
family: ant_direction_rllab
env_kwargs: {}           # rllab's conventions are the env's defaults
iterations: 1000         # TRPO iterations per direction (the reference's 2000 for both)
trajs_per_task: 100      # trajectories per iteration (reference: 20 000 steps, 100 x 200)
horizon: 200             # steps per trajectory (reference max_path_length 200)
max_kl: 0.01             # TRPO mean-KL bound (reference step_size 0.01)
cg_iters: 10             # conjugate-gradient iterations (rllab default)
hidden_sizes: [100, 100] # Gaussian MLP, ReLU (reference)
init_std: 1.0            # initial std (rllab GaussianMLPPolicy init_std 1.0)
seed: 0                  # master seed (each expert's seed derives from it and the task)
keep_best: true          # keep the best iteration's parameters
eval_trajs: 20           # rollouts that measure R_expert
eval_seed: 0
lookup: nearest          # the grid holds both tasks: every lookup is exact
grid:
  direction: [-1.0, 1.0]
