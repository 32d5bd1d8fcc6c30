# Task distribution of the 'tensegrity_incline' family (aedist_ros/sim/tensegrity.py), i.e. what
# TensegrityEnv.sample_tasks (MAML's task sampler) draws. Read with yaml.safe_load and validated
# by aedist_ros.sim.tensegrity.load_family_config: unknown keys, unknown distributions and values
# outside the allowed ranges raise ValueError; a missing key takes the default shown here.
#
# Each parameter is either a number (fixed) or one of
#   {distribution: fixed,   value: v}
#   {distribution: uniform, low: a, high: b}        U(a, b)
#   {distribution: choice,  values: [v1, v2, ...]}  drawn uniformly from the list
family: tensegrity_incline

# slope along the heading in degrees: positive = uphill ahead, negative = downhill;
# allowed range [-30, 30]
incline:
  distribution: uniform
  low: -30.0
  high: 30.0

# direction of travel in the world x-y plane, degrees in [-180, 180]. The robot's start pose
# turns with it and observations are in the heading frame, so the heading does not change the
# dynamics; it is kept fixed.
heading:
  distribution: fixed
  value: 0.0

# evaluation grid for pairwise transfer studies (aedist_ros.sim.tensegrity.sweep_tasks):
# inclines in degrees within [-30, 30], one heading
sweep:
  incline: [-30.0, -20.0, -10.0, 0.0, 10.0, 20.0, 30.0]
  heading: 0.0
