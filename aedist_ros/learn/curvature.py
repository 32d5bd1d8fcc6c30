"""Exact curvature of MAML-TRPO's outer objective for :class:`GaussianMLPPolicy`, by hand.

At the sampling policy the Hessian of the outer step's mean KL is

    ``H = sum_i A_i^T G_i A_i``,

``A_i = d theta'_i / d theta = prod_k (I - alpha H_ik)`` the Jacobian of task ``i``'s inner
steps (``H_ik``: the Hessian of the inner REINFORCE loss at the ``k``-th inner iterate, a
symmetric matrix) and ``G_i = J_i^T F_i J_i / M`` the Gauss-Newton (Fisher) matrix of the
post-adaptation Gaussian policy on task ``i``'s validation steps (``J_i``: Jacobian of the
per-step mean and log-std wrt the adapted parameters, ``F_i``: the Gaussian Fisher metric).
:class:`MLPCurvature` applies ``H`` to a vector as ``A^T (G (A v))``, every factor an explicit
batched matrix product over all tasks at once (Pearlmutter's R-operator for ``H_ik v``), from
activations computed once per meta-update and reused by every conjugate-gradient iteration.
The alternative (``hvp_method='fisher_autograd'``) differentiates autograd's graph of the
second-order inner step twice per product, about twice the arithmetic plus the graph's
bookkeeping. The meta-gradient is ``sum_i A_i^T g_i`` the same way (``g_i``: the surrogate's
gradient wrt task ``i``'s adapted parameters). With ``first_order`` the inner steps count as
constants (``A_i = I``). An inner step on a subset of the parameters (``inner_params``, e.g.
only ``mu.bias``) is ``theta - alpha P g`` with ``P`` the 0/1 diagonal projection onto that
subset, so each factor becomes ``I - alpha P H_ik`` (forward: ``v - alpha P (H v)``) and its
transpose ``I - alpha H_ik P`` (backward: ``w - alpha H (P w)``): still exact. A learned
per-entry step size (Meta-SGD: ``alpha`` a vector, ``inner_lr``) is a further block of the
meta-parameters: ``theta_{k+1} = theta_k - alpha (.) P g_k`` has the Jacobian ``I - diag(alpha)
P H_k`` in ``theta`` (backward ``w - H_k P (alpha (.) w)``) and ``-diag(P g_k)`` in ``alpha``
(forward ``- P g_k (.) v_alpha``, backward ``- P g_k (.) w`` summed over the tasks), ``g_k`` the
inner gradient at the ``k``-th iterate (a constant with ``first_order``, where the ``theta``
block is ``I``). Same values as the autograd paths up to rounding (tested against them and
against finite differences).

Supported: :class:`GaussianMLPPolicy` (and subclasses that keep its stacked forward) with
``relu`` or ``tanh`` hidden layers; :func:`supports` says whether a policy qualifies.
"""
from __future__ import annotations

from collections import OrderedDict
from typing import Optional, Sequence

import torch

from aedist_ros.learn.policy import GaussianMLPPolicy


def supports(policy) -> bool:
    """Whether :class:`MLPCurvature` computes this policy's curvature (else use autograd)."""
    return (isinstance(policy, GaussianMLPPolicy)
            and type(policy).mean_log_std_stacked is GaussianMLPPolicy.mean_log_std_stacked
            and policy.activation in ("relu", "tanh"))


class _Net:
    """Stacked forward pass of the policy network at fixed parameters, with what the
    first- and second-order backward passes need (post-activations and activation slopes).

    ``params``: the policy's parameters in layer order (hidden weights and biases, ``mu``'s,
    ``log_std``), each with a leading task axis ``M``; ``obs (M, N, obs_dim)``. Buffers for
    the products are allocated once and reused (large fresh tensors cost page faults on every
    product).
    """

    def __init__(self, policy: GaussianMLPPolicy, params: Sequence[torch.Tensor],
                 obs: torch.Tensor) -> None:
        self.tanh = policy.activation == "tanh"
        self.p = list(params)
        self.n_lin = len(policy.hidden) + 1
        self.xs = [obs]                 # xs[l]: input of linear layer l
        self.ds = []                    # ds[l]: activation slope after linear layer l
        x = obs
        for li in range(self.n_lin - 1):
            a = torch.baddbmm(self.b(li).unsqueeze(1), x, self.w(li).transpose(1, 2))
            if self.tanh:
                x = torch.tanh(a)
                d = 1.0 - x * x
            else:
                x = torch.relu(a)
                d = (a > 0).to(a.dtype)
            del a
            self.xs.append(x)
            self.ds.append(d)
        li = self.n_lin - 1
        self.mean = torch.baddbmm(self.b(li).unsqueeze(1), x, self.w(li).transpose(1, 2))
        self.log_std = self.p[-1]       # (M, A)
        self._bufs: dict = {}

    def w(self, li: int) -> torch.Tensor:
        return self.p[2 * li]

    def b(self, li: int) -> torch.Tensor:
        return self.p[2 * li + 1]

    def buf(self, key, like_shape) -> torch.Tensor:
        t = self._bufs.get(key)
        if t is None or tuple(t.shape) != tuple(like_shape):
            t = torch.empty(like_shape, dtype=self.mean.dtype)
            self._bufs[key] = t
        return t

    def r_forward(self, v: Sequence[torch.Tensor]) -> tuple[list, torch.Tensor]:
        """Directional derivatives along parameter direction ``v`` (stacked, same layout):
        ``rx[l]`` of the layer inputs (``rx[0]`` is None: the observations do not move) and
        of the mean."""
        rx: list = [None]
        for li in range(self.n_lin):
            x = self.xs[li]
            shape = x.shape[:2] + (self.w(li).shape[1],)
            out = self.buf(("rx", li), shape)
            torch.baddbmm(v[2 * li + 1].unsqueeze(1), x, v[2 * li].transpose(1, 2), out=out)
            if rx[li] is not None:
                out.baddbmm_(rx[li], self.w(li).transpose(1, 2))
            if li < self.n_lin - 1:
                out.mul_(self.ds[li])
            rx.append(out)
        return rx[:-1], rx[-1]

    def backward(self, q: torch.Tensor, extra: Optional[tuple] = None,
                 keep: bool = False) -> tuple[list, list, list]:
        """Parameter gradients (stacked, log-std excluded) of ``sum(mean * q)`` at fixed
        activations, with ``extra = (v, rx, gs, es)`` the further terms of the R-operator of
        a backward pass (its direction ``v``, :meth:`r_forward`'s ``rx``, that pass's
        pre-activation gradients ``gs`` and, for tanh, ``es[l] = -2 x_l * dL/dx_l``).

        Returns ``(grads, gs, es)``; ``gs``/``es`` are only filled (in fresh tensors) with
        ``keep``.
        """
        n = self.n_lin
        grads: list = [None] * (2 * n)
        gs: list = [None] * n
        es: list = [None] * n
        g = q
        for li in range(n - 1, -1, -1):
            x = self.xs[li]
            gw = torch.bmm(g.transpose(1, 2), x)
            if extra is not None and li > 0:
                gw.baddbmm_(extra[2][li].transpose(1, 2), extra[1][li])
            grads[2 * li] = gw
            grads[2 * li + 1] = g.sum(1)
            if keep:
                gs[li] = g
            if li == 0:
                break
            gx = torch.empty(x.shape, dtype=x.dtype) if keep else self.buf(("gx", li), x.shape)
            torch.bmm(g, self.w(li), out=gx)
            if extra is not None:
                gx.baddbmm_(extra[2][li], extra[0][2 * li])
            if keep and self.tanh:
                es[li] = -2.0 * x * gx
            g = gx.mul_(self.ds[li - 1])
            if extra is not None and self.tanh:
                g.addcmul_(extra[3][li], extra[1][li])
        return grads, gs, es


class _Reinforce:
    """``L_i = -sum_r c_ir log pi(a_ir | s_ir)`` per task at the parameters of ``net``: its
    gradient (the inner step's; or the TRPO surrogate's at the sampling policy, with ``c``
    scaled by the task weights) and, with ``hessian``, products with its per-task Hessian."""

    def __init__(self, net: _Net, actions: torch.Tensor, c: torch.Tensor,
                 hessian: bool) -> None:
        self.net = net
        e2 = torch.exp(-2.0 * net.log_std).unsqueeze(1)            # (M, 1, A)
        resid = actions - net.mean
        ce2 = c.unsqueeze(-1) * e2                                 # (M, N, A)
        delta = -ce2 * resid                                       # dL / dmean
        s2 = (ce2 * resid * resid).sum(1)                          # sum_r c z^2, (M, A)
        del resid
        grads, gs, es = net.backward(delta, keep=hessian)
        #: the gradient (stacked, layer order); dL/dls = sum_r c (1 - z^2)
        self.grad = grads + [c.sum(1, keepdim=True) - s2]
        if hessian:
            self.ce2, self.delta, self.s2, self.gs, self.es = ce2, delta, s2, gs, es

    def hvp(self, v: Sequence[torch.Tensor]) -> list:
        """Per-task Hessian-vector products ``H_i v_i`` (stacked in and out)."""
        rx, rmean = self.net.r_forward(v)
        # R{dL/dls} = -2 sum_r delta R{mean} + 2 s2 R{ls}
        r_ls = (self.delta * rmean).sum(1).mul_(-2.0).addcmul_(self.s2, v[-1], value=2.0)
        # R{dL/dmean} = c e^{-2 ls} R{mean} - 2 delta R{ls}
        rdelta = rmean.mul_(self.ce2).addcmul_(self.delta, v[-1].unsqueeze(1), value=-2.0)
        grads = self.net.backward(rdelta, (v, rx, self.gs, self.es))[0]
        return grads + [r_ls]


def _expand(tensors: Sequence[torch.Tensor], m: int) -> list:
    return [t.unsqueeze(0).expand(m, *t.shape) for t in tensors]


class MLPCurvature:
    """Meta-gradient and KL Hessian-vector products of one MAML-TRPO meta-update.

    Parameters
    ----------
    policy:
        The meta-policy (:func:`supports` must hold), at the sampling parameters.
    train_steps:
        One :class:`~aedist_ros.learn.maml.StackedEpisodes` per inner step (empty: plain
        multi-task TRPO).
    valid:
        The validation episodes (stacked).
    fast_lr, first_order:
        The inner step size and whether inner gradients count as constants.
    adapted:
        The adapted parameters the validation episodes were sampled with (stacked dict, by
        name); default: computed here (the same values up to rounding).
    moved:
        Names of the parameters the inner steps move (default None: all of them; MAML-TRPO
        passes :func:`aedist_ros.learn.maml.inner_param_names` of its ``inner_params``).
    inner_lr:
        A learned per-entry step size (Meta-SGD; name -> tensor of the parameter's shape, one
        for each moved parameter, in the policy's parameter order) that replaces ``fast_lr``
        and is a meta-parameter: flat vectors then hold the policy's parameters followed by
        these tensors (default None: ``fast_lr``, a constant).

    Attributes: ``adapted`` (stacked dict by name), ``mean``/``log_std`` of the adapted
    policy on the validation observations (``(M, N, A)``, ``(M, 1, A)``).
    """

    def __init__(self, policy: GaussianMLPPolicy, train_steps: Sequence, valid,
                 fast_lr: float, first_order: bool, adapted=None,
                 moved: Optional[Sequence[str]] = None, inner_lr=None) -> None:
        if not supports(policy):
            raise ValueError("MLPCurvature needs a GaussianMLPPolicy with relu or tanh "
                             f"hidden layers, got {type(policy).__name__}")
        m = valid.num_tasks
        self.m = m
        self.fast_lr = float(fast_lr)
        self.inner: list[_Reinforce] = []
        names = policy.param_names()
        own = policy.params()
        # the products work in layer order (hidden weight, bias, ..., mu, log_std); flat
        # vectors are in the policy's parameter order
        order = [n for pair in policy._layer_names for n in pair] + \
            ["mu.weight", "mu.bias", "log_std"]
        self._perm = [order.index(n) for n in names]
        self._sizes = [own[n].numel() for n in names]
        if moved is None:
            moved = names
        unknown = sorted(set(moved) - set(names))
        if unknown:
            raise ValueError(f"moved names unknown parameters {unknown}; the policy has "
                             f"{', '.join(names)}")
        #: per parameter in layer order: whether the inner steps move it (the projection P)
        self._moves = [n in moved for n in order]
        #: learned step size: names (policy order), their layer-order slots and sizes
        self._lr_names = [] if inner_lr is None else list(inner_lr)
        if sorted(self._lr_names) != (sorted(moved) if inner_lr is not None else []):
            raise ValueError(f"inner_lr needs one tensor for each moved parameter "
                             f"({', '.join(moved)}), got {', '.join(self._lr_names)}")
        self._lr_slots = [order.index(n) for n in self._lr_names]
        self._lr_sizes = [own[n].numel() for n in self._lr_names]
        #: the step size per parameter in layer order (a number or a tensor; None: not moved)
        self._alpha: list = [self.fast_lr if mv else None for mv in self._moves]
        for n, j in zip(self._lr_names, self._lr_slots):
            self._alpha[j] = inner_lr[n].detach().to(own[n].dtype)
        #: the inner gradients g_k per step (layer order, stacked), for the step size's block
        self._inner_grads: list = []
        with torch.no_grad():
            theta = _expand([own[n].detach() for n in order], m)
            need_steps = not first_order or adapted is None or bool(self._lr_names)
            for st in (train_steps if need_steps else ()):
                net = _Net(policy, theta, st.obs)
                rf = _Reinforce(net, st.actions, st.advantages * st.mask / st.count[:, None],
                                hessian=not first_order)
                if not first_order:
                    self.inner.append(rf)
                if self._lr_names:
                    self._inner_grads.append(rf.grad)
                theta = [p - a * g if a is not None else p
                         for p, g, a in zip(theta, rf.grad, self._alpha)]
            if adapted is not None:
                theta = [adapted[n].detach() for n in order]
            self._theta = theta
            #: the adapted parameters (stacked, by name)
            self.adapted = OrderedDict((n, theta[order.index(n)]) for n in names)
            self.post = _Net(policy, theta, valid.obs)
            self.valid = valid
            self.mean = self.post.mean
            self.log_std = self.post.log_std.unsqueeze(1)
            mask, count = valid.mask, valid.count
            self._w_mean = (mask / count[:, None] / m).unsqueeze(-1) \
                * torch.exp(-2.0 * self.log_std)
            self._w_ls = (2.0 / m) * (mask.sum(1) / count)[:, None]

    # -- chain rule through the inner steps ------------------------------------------------
    def _forward_chain(self, v: list, v_lr: list) -> list:
        # v <- (I - alpha P H_k) v - P g_k (.) v_lr, step by step
        for k in range(max(len(self.inner), len(self._inner_grads))):
            if k < len(self.inner):
                v = [a - s * b if s is not None else a
                     for a, b, s in zip(v, self.inner[k].hvp(v), self._alpha)]
            if self._inner_grads:
                v = list(v)
                g = self._inner_grads[k]
                for j, d in zip(self._lr_slots, v_lr):
                    v[j] = v[j] - g[j] * d
        return v

    def _backward_chain(self, w: list) -> torch.Tensor:
        # w <- (I - H_k P diag(alpha)) w, and the step size's part -sum_i P g_k (.) w
        w_lr = [torch.zeros(self._theta[j].shape[1:], dtype=self.mean.dtype)
                for j in self._lr_slots]
        for k in reversed(range(max(len(self.inner), len(self._inner_grads)))):
            if self._inner_grads:
                g = self._inner_grads[k]
                for i, j in enumerate(self._lr_slots):
                    w_lr[i] = w_lr[i] - (g[j] * w[j]).sum(0)
            if k < len(self.inner):
                pw = [s * a if s is not None else torch.zeros_like(a)
                      for a, s in zip(w, self._alpha)]
                w = [a - b for a, b in zip(w, self.inner[k].hvp(pw))]
        return torch.cat([w[j].sum(0).reshape(-1) for j in self._perm]
                         + [x.reshape(-1) for x in w_lr])

    def _unflatten(self, v: torch.Tensor) -> tuple[list, list]:
        parts = v.split(self._sizes + self._lr_sizes)
        n = len(self._sizes)
        out = [None] * n
        for part, j in zip(parts[:n], self._perm):
            out[j] = part.view(self._theta[j].shape[1:])
        v_lr = [part.view(self._theta[j].shape[1:])
                for part, j in zip(parts[n:], self._lr_slots)]
        return _expand(out, self.m), v_lr

    @torch.no_grad()
    def grad(self, task_weights: torch.Tensor) -> torch.Tensor:
        """Flat meta-gradient of the surrogate ``(1/M) sum_i w_i L_i`` at the sampling
        policy (where the likelihood ratio is 1)."""
        v = self.valid
        c = (task_weights / self.m)[:, None] * v.advantages * v.mask / v.count[:, None]
        return self._backward_chain(_Reinforce(self.post, v.actions, c, False).grad)

    @torch.no_grad()
    def fvp(self, v: torch.Tensor) -> torch.Tensor:
        """``H v`` for a flat vector ``v`` (the mean KL's Hessian, no damping)."""
        u = self._forward_chain(*self._unflatten(v))
        _, rmean = self.post.r_forward(u)
        grads = self.post.backward(rmean.mul_(self._w_mean))[0]
        return self._backward_chain(grads + [self._w_ls * u[-1]])
