"""Linear feature baseline (rllab's ``LinearFeatureBaseline``), fitted per task.

Features of a step at time ``t`` with observation ``s`` are
``[clip(s, -10, 10), clip(s, -10, 10)^2, u, u^2, u^3, 1]`` with ``u = t / 100``. The value
estimate is a ridge-regularised least-squares fit of the discounted returns on these features
over a task's valid steps: ``w = (X^T X + reg I)^-1 X^T y``; when the solve fails or yields
non-finite weights the regulariser is multiplied by 10 (at most 5 tries), as in the reference.
Inputs and outputs are numpy; the fit runs in float64 and batched over tasks (one
``(F, F)`` solve per task).
"""
from __future__ import annotations

import numpy as np
import torch

#: time-feature scale: ``u = t / TIME_SCALE`` (rllab uses 100)
TIME_SCALE = 100.0
#: observations are clipped to +-OBS_CLIP before building features
OBS_CLIP = 10.0


def features(obs: np.ndarray) -> np.ndarray:
    """Features ``(..., T, B, 2 * obs_dim + 4)`` for observations ``(..., T, B, obs_dim)``."""
    obs = np.asarray(obs, dtype=np.float64)
    d = obs.shape[-1]
    t_len = obs.shape[-3]
    # built in place in one output array (the same values as clipping, squaring and
    # concatenating the parts, without the intermediate arrays)
    out = np.empty(obs.shape[:-1] + (2 * d + 4,))
    s = out[..., :d]
    np.clip(obs, -OBS_CLIP, OBS_CLIP, out=s)
    np.multiply(s, s, out=out[..., d:2 * d])
    u = (np.arange(t_len, dtype=np.float64) / TIME_SCALE)[:, None, None]
    out[..., 2 * d:2 * d + 1] = u
    out[..., 2 * d + 1:2 * d + 2] = u * u
    out[..., 2 * d + 2:2 * d + 3] = u ** 3
    out[..., 2 * d + 3] = 1.0
    return out


def fit_predict(obs: np.ndarray, returns: np.ndarray, mask: np.ndarray,
                reg_coeff: float = 1e-5) -> np.ndarray:
    """Fit one linear baseline per task and return its predictions.

    Parameters
    ----------
    obs:
        ``(M, T, B, obs_dim)`` observations (``M`` tasks, ``T`` steps, ``B`` trajectories).
    returns:
        ``(M, T, B)`` discounted returns (regression targets).
    mask:
        ``(M, T, B)`` 1 for valid steps, 0 after an episode ended.
    reg_coeff:
        Initial ridge coefficient (default 1e-5, as in the reference).

    Returns
    -------
    ``(M, T, B)`` baseline values, zero at invalid steps.
    """
    if not (reg_coeff > 0 and np.isfinite(reg_coeff)):
        raise ValueError(f"reg_coeff must be a positive finite number, got {reg_coeff!r}")
    # torch (float64) instead of numpy for the products and solves: it honours
    # torch.set_num_threads, while numpy's BLAS may spin extra threads on a busy machine
    x = torch.from_numpy(features(obs))
    m = torch.from_numpy(np.asarray(mask, dtype=np.float64))
    y = torch.from_numpy(np.asarray(returns, dtype=np.float64))
    n_tasks, f = x.shape[0], x.shape[-1]
    xf = x.reshape(n_tasks, -1, f)
    mf = m.reshape(n_tasks, -1)
    yf = y.reshape(n_tasks, -1)
    xp, mp, yp = xf, mf, yf
    valid = mf > 0
    n_max = max(int(valid.sum(1).max()), 1)
    if n_max < mf.shape[1]:      # early-ended episodes: regress on the valid rows only
        order = torch.argsort((~valid).to(torch.int8), dim=1, stable=True)[:, :n_max]
        xp = torch.gather(xf, 1, order[..., None].expand(-1, -1, f))
        mp, yp = torch.gather(mf, 1, order), torch.gather(yf, 1, order)
    # a mask of ones leaves the features as they are (x * 1.0 == x): skip the product then
    xmt = (xp if bool((mp == 1.0).all()) else xp * mp[..., None]).transpose(1, 2)
    xtx = xmt @ xp                                             # (M, F, F)
    xty = (xmt @ yp[..., None])[..., 0]                        # (M, F)
    eye = torch.eye(f, dtype=torch.float64)
    coeffs = torch.zeros(n_tasks, f, dtype=torch.float64)
    todo = torch.ones(n_tasks, dtype=torch.bool)
    reg = float(reg_coeff)
    for _ in range(5):
        w, info = torch.linalg.solve_ex(xtx + reg * eye, xty)
        ok = todo & (info == 0) & torch.isfinite(w).all(dim=1)
        coeffs[ok] = w[ok]
        todo &= ~ok
        if not bool(todo.any()):
            break
        reg *= 10.0
    values = (xf @ coeffs[..., None])[..., 0].reshape(y.shape)
    return (values * m).numpy()


class LinearFeatureBaseline:
    """Single-task convenience wrapper: ``fit(obs, returns, mask)`` then ``predict(obs)``.

    Arrays are ``(T, B, obs_dim)`` and ``(T, B)``.
    """

    def __init__(self, reg_coeff: float = 1e-5) -> None:
        if not (reg_coeff > 0 and np.isfinite(reg_coeff)):
            raise ValueError(f"reg_coeff must be a positive finite number, got {reg_coeff!r}")
        self.reg_coeff = float(reg_coeff)
        self.coeffs: np.ndarray | None = None

    def fit(self, obs: np.ndarray, returns: np.ndarray, mask: np.ndarray) -> None:
        """Least-squares fit of ``returns`` on the features of the valid steps."""
        x = features(obs).reshape(-1, 2 * np.shape(obs)[-1] + 4)
        m = np.asarray(mask, dtype=np.float64).reshape(-1)
        y = np.asarray(returns, dtype=np.float64).reshape(-1)
        xm = x * m[:, None]
        reg = self.reg_coeff
        for _ in range(5):
            try:
                w = np.linalg.solve(xm.T @ x + reg * np.eye(x.shape[1]), xm.T @ y)
            except np.linalg.LinAlgError:
                w = None
            if w is not None and np.isfinite(w).all():
                self.coeffs = w
                return
            reg *= 10.0
        self.coeffs = np.zeros(x.shape[1])

    def predict(self, obs: np.ndarray) -> np.ndarray:
        """Values ``(T, B)`` for observations ``(T, B, obs_dim)`` (zeros before ``fit``)."""
        x = features(obs)
        if self.coeffs is None:
            return np.zeros(x.shape[:-1])
        return x @ self.coeffs
