# The tensegrity incline graph (README command 1): four inclines, lockstep, recorded.
# Sections are /**/<node> (rcl matching rules): they apply in any namespace (__ns:=/robot1).
/**/sim_node:
  ros__parameters:
    task_ids: [incline_00, incline_10, incline_20, incline_30]
    task_specs: ["tensegrity_incline:incline=0", "tensegrity_incline:incline=10",
                 "tensegrity_incline:incline=20", "tensegrity_incline:incline=30"]
    mode: lockstep
    action_timeout_s: 10.0
    fallback: zero
    horizon: 100
    max_episodes: 4
    seed: 0
/**/policy_node:
  ros__parameters:
    adapt_after_episodes: 2
    adapt_steps: 1
    adapt_step_size: 0.1
    deterministic: false
    seed: 0
/**/aedist_node:
  ros__parameters:
    metric: ae
    source: incline_00
    min_source_samples: 200
    min_target_samples: 64
    score_period_s: 3.0
    seed: 0
/**/recorder_node:
  ros__parameters:
    exclude: ["/rosout", "/parameter_events"]
    discovery_period_s: 0.2
