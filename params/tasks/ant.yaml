# Task distributions of the Ant families (aedist_ros/sim/ant.py), i.e. what AntEnv.sample_tasks
# (MAML's task sampler) draws. Read with yaml.safe_load and validated by
# aedist_ros.sim.ant.load_family_config: unknown families or keys and values outside the allowed
# ranges raise ValueError; a missing family or key takes the default shown here.

ant_direction:
  # running direction along x, drawn uniformly from this list; each entry must be -1 or +1
  directions: [-1, 1]

ant_velocity:
  # target forward velocity in m/s, drawn from U(low, high); [low, high] within [0, 3]
  velocity: [0.0, 3.0]

ant_goal:
  # goal position of the torso in m, x ~ U(goal_x) and y ~ U(goal_y); each within [-3, 3]
  goal_x: [-3.0, 3.0]
  goal_y: [-3.0, 3.0]
