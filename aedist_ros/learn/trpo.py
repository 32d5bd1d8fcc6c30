"""TRPO building blocks: flat parameter vectors, conjugate gradient, backtracking line search.

The natural-gradient step solves ``(H + damping I) s = g`` by conjugate gradient with
Hessian-vector products ``v -> H v`` of the mean KL (never forming ``H``), scales ``s`` so the
quadratic KL model equals ``max_kl`` and backtracks (``theta - ratio^k * step``) until the
surrogate loss improves and the KL constraint holds (Schulman et al. 2015; rllab's
``ConjugateGradientOptimizer``).
"""
from __future__ import annotations

import math
from typing import Callable, Iterable, Sequence

import torch


def flat(tensors: Iterable[torch.Tensor]) -> torch.Tensor:
    """Concatenate tensors into one flat vector."""
    return torch.cat([t.reshape(-1) for t in tensors])


def flat_grad(output: torch.Tensor, inputs: Sequence[torch.Tensor], *,
              create_graph: bool = False, retain_graph: bool = False) -> torch.Tensor:
    """Gradient of a scalar ``output`` wrt ``inputs`` as one flat vector (zeros if unused)."""
    grads = torch.autograd.grad(output, list(inputs), create_graph=create_graph,
                                retain_graph=retain_graph or create_graph, allow_unused=True)
    return flat(g if g is not None else torch.zeros_like(x) for g, x in zip(grads, inputs))


def get_flat_params(params: Sequence[torch.Tensor]) -> torch.Tensor:
    """Current values of ``params`` as one detached flat vector."""
    return flat(p.detach() for p in params).clone()


@torch.no_grad()
def set_flat_params(params: Sequence[torch.Tensor], vector: torch.Tensor) -> None:
    """Copy a flat vector into ``params`` in place (inverse of :func:`get_flat_params`)."""
    i = 0
    for p in params:
        n = p.numel()
        p.copy_(vector[i:i + n].view_as(p))
        i += n
    if i != vector.numel():
        raise ValueError(f"vector has {vector.numel()} entries, parameters need {i}")


def conjugate_gradient(avp: Callable[[torch.Tensor], torch.Tensor], b: torch.Tensor,
                       iters: int = 10, residual_tol: float = 1e-10,
                       return_product: bool = False):
    """Approximately solve ``A x = b`` for symmetric positive definite ``A`` given ``v -> A v``.

    At most ``iters`` iterations; stops early when the squared residual norm falls below
    ``residual_tol``. With ``return_product`` returns ``(x, A x)``, ``A x`` taken as
    ``b - r`` from the final residual ``r`` (exact in exact arithmetic: CG updates ``x`` and
    ``r`` with the same products), which saves the product a caller would otherwise spend.
    """
    if iters < 1:
        raise ValueError(f"iters must be a positive integer, got {iters!r}")
    x = torch.zeros_like(b)
    r = b.clone()
    p = b.clone()
    rdotr = torch.dot(r, r)
    for _ in range(int(iters)):
        if float(rdotr) < residual_tol:
            break
        z = avp(p)
        pz = torch.dot(p, z)
        if not float(pz) > 0.0:       # A not positive definite along p: stop here
            break
        alpha = rdotr / pz
        x = x + alpha * p
        r = r - alpha * z
        new_rdotr = torch.dot(r, r)
        p = r + (new_rdotr / rdotr) * p
        rdotr = new_rdotr
    return (x, b - r) if return_product else x


def natural_step(g: torch.Tensor, hvp: Callable[[torch.Tensor], torch.Tensor], max_kl: float,
                 cg_iters: int = 10):
    """Full TRPO step ``s * sqrt(2 max_kl / s^T H s)`` for gradient ``g`` (descent direction
    is ``-step``; ``H s`` comes from conjugate gradient's residual, no extra product).
    Returns ``(step, expected_improvement)``; ``step`` is None when the quadratic model is
    degenerate (zero gradient or non-positive curvature)."""
    s, hs = conjugate_gradient(hvp, g, cg_iters, return_product=True)
    shs = float(torch.dot(s, hs))
    if not (shs > 0.0 and math.isfinite(shs)):
        return None, 0.0
    scale = math.sqrt(2.0 * max_kl / shs)
    step = s * scale
    return step, float(torch.dot(g, step))


def gradient_step(g: torch.Tensor, hvp: Callable[[torch.Tensor], torch.Tensor],
                  max_kl: float):
    """The plain gradient scaled to the trust region: ``g * sqrt(2 max_kl / g^T H g)`` (one
    product, no conjugate gradient). This is what rllab's ConjugateGradientOptimizer computes
    when its finite-difference product (``base_eps`` 1e-8 on float32 parameters) underflows to
    zero on conjugate gradient's first vector: CG then returns the gradient over the damping,
    and the step size comes from a product on that (large) vector, which does resolve.
    Returns ``(step, expected_improvement)`` as :func:`natural_step`."""
    hs = hvp(g)
    shs = float(torch.dot(g, hs))
    if not (shs > 0.0 and math.isfinite(shs)):
        return None, 0.0
    step = g * math.sqrt(2.0 * max_kl / shs)
    return step, float(torch.dot(g, step))


def line_search(evaluate: Callable[[], tuple[float, float]],
                params: Sequence[torch.Tensor], old_flat: torch.Tensor, step: torch.Tensor,
                loss_before: float, max_kl: float, backtrack_ratio: float = 0.8,
                max_steps: int = 15) -> dict:
    """Backtracking line search on ``theta = old - ratio^k * step``.

    ``evaluate()`` is called after the candidate was written into ``params`` and returns
    ``(loss, kl)``. A candidate is accepted when ``loss < loss_before`` and ``kl <= max_kl``.
    When none is, the old parameters are restored. Returns a dict with ``accepted``,
    ``ls_steps`` (candidates tried), ``loss`` and ``kl`` of the final parameters and
    ``step_fraction`` (``ratio^k`` of the accepted step, 0 when rejected).
    """
    for k in range(int(max_steps)):
        frac = backtrack_ratio ** k
        set_flat_params(params, old_flat - frac * step)
        loss, kl = evaluate()
        if math.isfinite(loss) and math.isfinite(kl) and loss < loss_before and kl <= max_kl:
            return {"accepted": True, "ls_steps": k + 1, "loss": loss, "kl": kl,
                    "step_fraction": frac}
    set_flat_params(params, old_flat)
    return {"accepted": False, "ls_steps": int(max_steps), "loss": loss_before, "kl": 0.0,
            "step_fraction": 0.0}
