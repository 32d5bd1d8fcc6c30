"""Transfer metrics on <s, a, s'> tuples: AEDist, VAEDist, RecurrentAEDist, RBMDist (ROS-free).

Typical use::

    from aedist_ros.metric import TransitionSet, make_metric
    m = make_metric("ae", latent=8, epochs=50).fit(source_set)
    result = m.score(target_set)        # DistanceResult(value=..., per_dim=..., status='ok')

See :mod:`aedist_ros.metric.data` for the standardisation convention (source statistics applied
to every target), :mod:`aedist_ros.metric.base` for the shared interface,
:mod:`aedist_ros.metric.matrix` for pairwise matrices and clustering and
:mod:`aedist_ros.metric.weights` for the Algorithm 1 weights.
"""
from aedist_ros.metric.data import Standardizer, TransitionSet
from aedist_ros.metric.base import (DistanceResult, MetricConfig, NotFittedError,
                                    TrainingDivergedError, TransferMetric, load_metric,
                                    make_metric, metric_kinds)
from aedist_ros.metric.ae import AEConfig, AEDist
from aedist_ros.metric.vae import VAEConfig, VAEDist
from aedist_ros.metric.recurrent import RecurrentAEDist, RecurrentConfig, build_windows
from aedist_ros.metric.rbm import RBMConfig, RBMDist
from aedist_ros.metric.matrix import (cluster_tasks, pairwise_matrix, pairwise_scores,
                                      plot_dendrogram, plot_matrix, to_json, to_markdown)
from aedist_ros.metric.weights import (RunningReference, aedist_task_weights,
                                       sample_weights_for, transfer_loss_weights)

__all__ = [
    "TransitionSet", "Standardizer", "DistanceResult", "MetricConfig", "TransferMetric",
    "NotFittedError", "TrainingDivergedError", "make_metric", "load_metric", "metric_kinds",
    "AEConfig", "AEDist", "VAEConfig", "VAEDist", "RecurrentConfig", "RecurrentAEDist",
    "build_windows", "RBMConfig", "RBMDist",
    "pairwise_matrix", "pairwise_scores", "cluster_tasks", "plot_matrix", "plot_dendrogram",
    "to_markdown", "to_json",
    "transfer_loss_weights", "aedist_task_weights", "sample_weights_for", "RunningReference",
]
