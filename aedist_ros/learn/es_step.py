"""A zero-order adaptation step: evolution strategies on a subset of the policy's parameters.

The ES gradient estimate of Salimans et al. (2017), which ES-MAML (Song et al., ICLR 2020) uses
as MAML's inner step: perturb the named parameters ``theta`` by ``sigma * eps_i`` (antithetic
pairs ``+eps, -eps``), score each perturbed policy with one episode return ``R_i``, and step

    theta' = theta + step_size * sum_i (R_i - mean R) eps_i / (n sigma)

(ascent on the return). It explores in parameter space, so it sees a better basin a few sigma
away where the action-noise gradient of a VPG step sees only the local slope (the tensegrity's
context line: results/tensegrity_locomotion/README.md, "A learned context"). Pure, as
learn2learn's ``adapt``: returns new tensors for the moved parameters, the others unchanged.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, Mapping, Sequence

import numpy as np
import torch

#: Reset seeds of the ES episodes start here above the evaluation's own (seed .. seed + N - 1),
#: so that the step never scores itself on the episodes it is evaluated on.
ES_RESET_SEED_OFFSET = 500


@dataclass(frozen=True)
class ESStep:
    """One ES step's settings. ``sigma``: perturbation scale (parameter units, > 0);
    ``step_size``: the step along the estimate (> 0); ``episodes``: perturbed policies scored
    per step (even, >= 2: antithetic pairs)."""
    sigma: float
    step_size: float
    episodes: int

    def __post_init__(self):
        for name in ("sigma", "step_size"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) \
                    or v <= 0:
                raise ValueError(f"ES {name} must be a finite number > 0, got {v!r}")
        e = self.episodes
        if isinstance(e, bool) or not isinstance(e, int) or e < 2 or e % 2:
            raise ValueError(f"ES episodes must be an even integer >= 2 (antithetic pairs), "
                             f"got {e!r}")


def es_step_of(config: Mapping) -> ESStep:
    """The ES step an ES-MAML config (``algo: es_maml``; a config dict or mapping) meta-trains
    and adapts with: ``es_sigma``, step ``fast_lr``, ``trajs_per_task`` episodes."""
    return ESStep(float(config["es_sigma"]), float(config["fast_lr"]),
                  int(config["trajs_per_task"]))


def es_adapt(params: Mapping[str, torch.Tensor], names: Sequence[str],
             episode_return: Callable[[dict, int], float], step: ESStep,
             rng: np.random.Generator) -> dict[str, torch.Tensor]:
    """``params`` after one ES step on ``names``; ``episode_return(params, i)`` scores the
    i-th perturbed policy (one episode). The perturbations come from ``rng`` (standard normal,
    ``episodes / 2`` draws of the flattened subset, then their negatives)."""
    names = list(names)
    if not names:
        raise ValueError("es_adapt needs at least one parameter name")
    missing = [n for n in names if n not in params]
    if missing:
        raise ValueError(f"es_adapt: no parameter(s) {', '.join(missing)} in "
                         f"{', '.join(params)}")
    sizes = [params[n].numel() for n in names]
    half = rng.standard_normal((step.episodes // 2, sum(sizes)))
    eps = np.concatenate([half, -half])

    def moved(flat: np.ndarray) -> dict[str, torch.Tensor]:
        out, at = dict(params), 0
        for n, size in zip(names, sizes):
            p = params[n]
            d = torch.as_tensor(flat[at:at + size], dtype=p.dtype).reshape(p.shape)
            out[n] = p.detach() + d
            at += size
        return out

    returns = np.array([float(episode_return(moved(step.sigma * e), i))
                        for i, e in enumerate(eps)])
    grad = (returns - returns.mean()) @ eps / (step.episodes * step.sigma)
    return moved(step.step_size * grad)
