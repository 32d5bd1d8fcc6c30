"""Sanity properties of AEDist on the project's real environments (ROS-free).

What is checked (the seed paper's AEDist, sections 2.1-2.4: an autoencoder trained on the
``<s, a, s'>`` tuples of a source task A; its mean reconstruction error on a target task B's
tuples, standardised with A's statistics, is ``AEDist(A -> B)``):

* **Tensegrity inclines** (seed paper, section 4): ``AEDist(0 deg -> 0 deg) < AEDist(0 deg -> 30
  deg)``, and along the sweep ``0 -> {0, 10, 20, 30}`` the distance grows with the incline
  difference. Two behaviours are collected on every incline: uniform random actions and the
  scripted open-loop rolling gait of :mod:`aedist_ros.sim.gait`. Both are open loop (the
  action distribution is the same on every incline), so any difference between the tuple sets
  comes from the dynamics alone.
* **Ant forward / backward**: the Ant's dynamics are identical for ``direction = +1`` and
  ``-1`` (the direction only enters the reward, which is not part of the tuple), so the tuples
  only differ through the behaviour of the policy. :class:`AntGaitPolicy` is a scripted
  open-loop trot whose travel direction flips with the sign of the hip-to-ankle phase offset;
  the measured torso speeds are reported. AEDist on Ant fwd/bwd therefore measures a
  *behaviour* difference, not a dynamics difference. Cached TRPO experts
  (:mod:`aedist_ros.learn.experts`) can be used instead when they exist (``--ant-experts``).
* **Order independence**: scoring a row-shuffled copy of a target gives the identical value;
  fitting on a row-shuffled copy of the source after :func:`canonical_order` gives the identical
  model and value (without it the training minibatches follow the row order, so the value
  differs by a seed-like amount, which is reported too).

Honest self-distance: every task is collected twice, a *train* set (the metric is fitted on it)
and an independent *eval* set (other reset seeds and policy noise), and every cell
``M[i, j]`` scores the eval set of task ``j`` with the metric fitted on the train set of task
``i``. The diagonal is therefore measured on held-out episodes, never on training samples, and
every cell of a row sees the same amount of data.

Command line::

    python -m aedist_ros.experiments.sanity --out results/ [--quick] [--seed 0]

writes ``aedist_sanity.json``, ``aedist_sanity.md`` and the heatmaps
``aedist_sanity_tensegrity.png`` (uniform random actions) and
``aedist_sanity_tensegrity_gait.png`` into ``--out``.

Modules: :mod:`.policies`, :mod:`.collect`, :mod:`.metrics`, :mod:`.checks` (the run),
:mod:`.report` and :mod:`.cli`.
"""
from __future__ import annotations

from aedist_ros.experiments.sanity.policies import (PolicyFn, UniformPolicy, TensegrityGaitPolicy,
                                                    ANT_HIP_SIGN, ANT_LEG_PHASE, AntGaitPolicy,
                                                    ExpertPolicy)
from aedist_ros.experiments.sanity.collect import (derive_seed, tensegrity_task, ant_task, collect,
                                                   mean_speed, canonical_order, drop_obs_dims)
from aedist_ros.experiments.sanity.metrics import (DEFAULT_METRIC_CONFIGS, QUICK_METRIC_CONFIGS,
                                                   fit_metric, cross_matrix, order_independence,
                                                   source_order_independence, is_increasing)
from aedist_ros.experiments.sanity.checks import (SCHEMA, SanityBudget, run_sanity)
from aedist_ros.experiments.sanity.report import (render_markdown, write_outputs)
from aedist_ros.experiments.sanity.cli import (build_parser, main)

__all__ = [
    "DEFAULT_METRIC_CONFIGS", "QUICK_METRIC_CONFIGS",
    "PolicyFn", "UniformPolicy", "TensegrityGaitPolicy", "ANT_HIP_SIGN", "ANT_LEG_PHASE",
    "AntGaitPolicy", "ExpertPolicy", "derive_seed", "tensegrity_task", "ant_task", "collect",
    "mean_speed", "canonical_order", "drop_obs_dims", "fit_metric", "cross_matrix",
    "order_independence", "source_order_independence", "is_increasing", "SCHEMA", "SanityBudget",
    "run_sanity", "render_markdown", "write_outputs", "build_parser", "main"
]
