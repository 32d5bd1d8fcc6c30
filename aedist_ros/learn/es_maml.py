"""ES-MAML (Song et al., ICLR 2020): MAML whose inner and outer steps are both evolution
strategies, for policies whose return is a stepped, non-smooth function of the parameters.

The objective is MAML's, with the ES adaptation operator ``U`` of
:func:`~aedist_ros.learn.evaluate.es_adapt_on_env` (the protocol ``evaluate_policy --inner-step
es`` runs):

    f(theta) = E_task[ J_task(U_task(theta)) ]

where ``J`` is the mean-action return. One meta-iteration:

1. draw ``meta_batch_size`` tasks and, per task, one outer perturbation ``g_j ~ N(0, I)`` of
   the parameters ``es_outer_params`` names and one seed ``s_j``;
2. for both members of each antithetic pair, ``theta +- es_outer_sigma g_j``: take
   ``num_inner_steps`` ES steps on the task (``trajs_per_task`` mean-action episodes at
   perturbations of scale ``es_sigma`` of ``inner_params``, step ``fast_lr``; seed ``s_j``),
   then score the adapted policy with ``es_post_episodes`` mean-action episodes (reset seeds
   ``s_j ..``). The two members share the task, the inner perturbations and every reset seed
   (common random numbers), so their difference is the effect of ``g_j`` alone;
3. ``grad = sum_j (f+_j - f-_j) g_j / (2 M es_outer_sigma)`` and an Adam ascent step of size
   ``es_outer_lr`` on ``es_outer_params``.

No gradient is taken anywhere: every number comes from deterministic episodes. The policy's
other parameters stay where they start (``init_checkpoint``). The scoring jobs run on
``num_workers`` processes (each job is one pair member: its inner step and its scoring
episodes); a job's result depends only on its inputs, so the run is the same whatever the
worker count (tested bitwise). A job that raises, or a worker process that dies, stops the
iteration with :class:`~aedist_ros.sim.parallel.WorkerError` naming the task and the seed.

Run directory, checkpoints and resumption as :class:`~aedist_ros.learn.train.Trainer`
(``train_maml --preset ... --out DIR [--resume]`` dispatches here for ``algo: es_maml``): the
checkpoint's trainer state holds the iteration, the best return and Adam's moments, its RNG
streams the task and perturbation generators, so a resumed run continues bitwise as if it
had not stopped (tested). Curve columns (:data:`ES_CURVE_COLUMNS`): ``episodes`` (mean-action
episodes run so far, evaluation excluded), ``pre_return`` (mean return of the inner steps'
perturbed episodes: about the return before adaptation), ``post_return`` (mean over the pairs'
members of the adapted policies' return), ``post_gain`` (their difference), ``grad_norm`` and
``step_norm`` (the outer estimate's and Adam's step's lengths), ``nan_episodes``, ``time_jobs``
(seconds in the scoring jobs) and, for the gait_context policy, ``context`` and
``basis_norm``.
"""
from __future__ import annotations

import json
import time
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from pathlib import Path
from typing import Optional, Union

import numpy as np
import torch

from aedist_ros.learn.checkpoint import CheckpointError, load_checkpoint, save_checkpoint
from aedist_ros.learn.config import ConfigError, MAMLConfig
from aedist_ros.learn.es_step import es_step_of
from aedist_ros.learn.evaluate import es_adapt_on_env, run_episode
from aedist_ros.learn.gait_policy import make_policy, policy_from_spec
from aedist_ros.learn.runloop import RunLoop
from aedist_ros.seeding import make_rng, seed_everything, spawn_seeds
from aedist_ros.sim.parallel import WorkerError, resolve_num_workers

#: columns of an ES-MAML learning curve (curve.csv / curve.json), in order
ES_CURVE_COLUMNS = ("iteration", "episodes", "wall_time", "pre_return", "post_return",
                    "post_gain", "grad_norm", "step_norm", "nan_episodes", "time_jobs")
#: Adam's moment decay rates and denominator offset (Kingma and Ba's defaults)
ADAM_BETAS = (0.9, 0.999)
ADAM_EPS = 1e-8
#: job seeds are drawn below this bound, so ``seed + ES_RESET_SEED_OFFSET + n`` stays a valid
#: reset seed
_SEED_BOUND = 2 ** 30


# -- scoring jobs (module level: they run in worker processes) --------------------------------
_CACHE: dict = {}


def _env_and_policy(family: str, env_kwargs: dict, policy_spec: dict):
    """This process's env of ``family`` and policy of ``policy_spec`` (built once each)."""
    key = ("env", family, json.dumps(env_kwargs, sort_keys=True))
    if key not in _CACHE:
        from aedist_ros.sim import make_env
        _CACHE[key] = make_env(family, **env_kwargs)
    pkey = ("policy", json.dumps(policy_spec, sort_keys=True))
    if pkey not in _CACHE:
        torch.set_num_threads(1)
        _CACHE[pkey] = policy_from_spec(policy_spec)
    return _CACHE[key], _CACHE[pkey]


def score_job(job: dict) -> dict:
    """One ES-MAML job: adapt ``job['params']`` on ``job['task']`` with the inner ES step(s),
    then score the result (and, with ``job['measure']``, the return after every step).

    Returns ``{"inner": [returns of the inner steps' episodes], "post": mean return after
    the last step, "steps": [mean return after 0..K steps] (measure only), "nan": episodes
    that diverged (inner and scoring; a diverged episode keeps the return up to its last
    finite state)}``, or ``{"error": text}`` when anything raised (the caller names the
    job)."""
    try:
        env, policy = _env_and_policy(job["family"], job["env_kwargs"], job["policy_spec"])
        env.set_task(job["task"])
        params = {n: torch.from_numpy(np.array(a)) for n, a in job["params"].items()}
        seed, n_post = int(job["seed"]), int(job["post_episodes"])
        nan = [0]

        def score(p) -> float:
            rows = [run_episode(env, policy, p, True, seed + i, np.random.default_rng(0))
                    for i in range(n_post)]
            nan[0] += sum(bool(r["nan"]) for r in rows)
            return float(np.mean([r["return"] for r in rows]))

        steps = [score(params)] if job.get("measure") else []
        inner: list = []
        step = job["step"]
        adapted = es_adapt_on_env(
            env, policy, params, job["names"], int(job["inner_steps"]), seed, step,
            each_step=(lambda k, p: steps.append(score(p))) if job.get("measure") else None,
            episodes=inner)
        post = steps[-1] if job.get("measure") else score(adapted)
        return {"inner": [r["return"] for r in inner], "post": post, "steps": steps,
                "nan": nan[0] + sum(bool(r["nan"]) for r in inner)}
    except Exception as exc:  # reported with the job's task and seed by the trainer
        return {"error": f"{type(exc).__name__}: {exc}"}


class ESMAMLTrainer(RunLoop):
    """ES-MAML trainer usable from Python (see the module docstring).

    The training loop, checkpoint folder and curve files are
    :class:`~aedist_ros.learn.runloop.RunLoop`'s, as the MAML-TRPO trainer's. Parameters and
    attributes as :class:`~aedist_ros.learn.train.Trainer` where they exist
    (``config``, ``out_dir``, ``policy``, ``iteration``, ``env_steps`` (here: episodes),
    ``history``, ``eval_history``, ``best_return``, ``best_iteration``), plus ``theta`` (the
    flat float64 vector of ``es_outer_params``) and ``adam`` (its moments and step count).
    """

    curve_columns = ES_CURVE_COLUMNS
    plot_lower = (("post_gain", "post-adaptation minus inner-step return"),)
    pre_label = "inner-step episodes"

    def __init__(self, config: MAMLConfig, out_dir: Union[str, Path, None] = None,
                 resume: bool = False, progress: bool = False) -> None:
        if not isinstance(config, MAMLConfig):
            raise TypeError(f"config must be a MAMLConfig, got {type(config).__name__}")
        config.validate()
        if config.algo != "es_maml":
            raise ConfigError(f"ESMAMLTrainer runs algo 'es_maml', the config has "
                              f"{config.algo!r}")
        self.config = config
        self.out_dir = Path(out_dir) if out_dir is not None else None
        self.progress = bool(progress)
        self.num_workers = resolve_num_workers(config.num_workers)
        seed_everything(config.seed)
        s_task, s_outer, s_eval_tasks, s_eval = spawn_seeds(config.seed, 4)
        self.task_rng = make_rng(s_task)
        self.outer_rng = make_rng(s_outer)
        self._eval_seed = int(make_rng(s_eval).integers(_SEED_BOUND))
        from aedist_ros.learn.sampler import _accepts
        from aedist_ros.sim import env_class, make_env
        #: the env's constructor arguments, as the MAML sampler's (``horizon`` where it takes
        #: one)
        self.env_kwargs = dict(config.env_kwargs)
        if "horizon" not in self.env_kwargs and _accepts(env_class(config.family), "horizon"):
            self.env_kwargs["horizon"] = int(config.horizon)
        self.env = make_env(config.family, **self.env_kwargs)
        obs_dim = int(np.prod(self.env.observation_space.shape))
        act_dim = int(np.prod(self.env.action_space.shape))
        self.policy = make_policy(config.policy_class, obs_dim, act_dim, config.hidden_sizes,
                                  config.activation, config.init_std, config.env_kwargs)
        if config.init_checkpoint:
            load_checkpoint(config.init_checkpoint, self.policy)
        from aedist_ros.learn.maml import inner_param_names
        own = list(self.policy.params())
        try:
            self.inner_names = list(inner_param_names(own, config.inner_params))
        except ValueError as exc:
            raise ConfigError(str(exc)) from None
        bad = [n for n in config.es_outer_params if n not in own]
        if bad:
            raise ConfigError(f"es_outer_params {bad} are no parameters of the "
                              f"{config.policy_class} policy; it has {', '.join(own)}")
        self.outer_names = list(config.es_outer_params)
        #: the inner ES step (the one evaluate_policy adapts the checkpoints with)
        self.step = es_step_of(config.to_dict())
        self.theta = self._flat()
        self.adam = {"m": np.zeros_like(self.theta), "v": np.zeros_like(self.theta), "t": 0}
        self.eval_tasks = self.env.sample_tasks(config.eval_num_tasks, make_rng(s_eval_tasks))
        self._reset_counters()
        self._pool: Optional[ProcessPoolExecutor] = None
        if resume:
            if self.out_dir is None:
                raise ValueError("resume=True needs out_dir (the run directory to continue)")
            self._resume()

    # -- parameters --------------------------------------------------------------------------
    def _flat(self) -> np.ndarray:
        p = self.policy.params()
        return np.concatenate([p[n].detach().numpy().reshape(-1).astype(np.float64)
                               for n in self.outer_names])

    def _params_at(self, theta: np.ndarray) -> dict:
        """Every policy parameter as numpy in the policy's dtype (float32: what the checkpoint
        stores, so that evaluate_policy runs exactly the trained policy), with
        ``es_outer_params`` set from the float64 ``theta``."""
        out, at = {}, 0
        for n, p in self.policy.params().items():
            out[n] = p.detach().numpy().copy()
        for n in self.outer_names:
            size, dtype = out[n].size, out[n].dtype
            out[n] = theta[at:at + size].reshape(out[n].shape).astype(dtype)
            at += size
        return out

    def _write_theta(self) -> None:
        params = self._params_at(self.theta)
        with torch.no_grad():
            for n, p in self.policy.params().items():
                p.copy_(torch.from_numpy(params[n]))

    # -- jobs --------------------------------------------------------------------------------
    def _job(self, theta, task, seed, measure=False) -> dict:
        cfg = self.config
        return {"family": cfg.family, "env_kwargs": self.env_kwargs,
                "policy_spec": self.policy.spec(), "params": self._params_at(theta),
                "task": task, "seed": int(seed), "names": self.inner_names,
                "step": self.step,
                "inner_steps": (cfg.eval_inner_steps if measure else cfg.num_inner_steps),
                "post_episodes": (cfg.eval_trajs_per_task if measure else
                                  cfg.es_post_episodes), "measure": measure}

    def _run_jobs(self, jobs: list[dict]) -> list[dict]:
        """Results of ``jobs`` in order (in this process with one worker, else on the pool)."""
        if self.num_workers == 1:
            results = [score_job(j) for j in jobs]
        else:
            if self._pool is None:
                import multiprocessing
                self._pool = ProcessPoolExecutor(self.num_workers,
                                                 mp_context=multiprocessing.get_context("spawn"))
            futures = [self._pool.submit(score_job, j) for j in jobs]
            results = []
            for j, f in zip(jobs, futures):
                try:
                    results.append(f.result())
                except BrokenProcessPool:
                    self.close()
                    raise WorkerError(f"an ES-MAML worker process died while scoring task "
                                      f"{j['task'].name} with seed {j['seed']}; resume from "
                                      "the last checkpoint") from None
        for j, r in zip(jobs, results):
            if "error" in r:
                self.close()
                raise WorkerError(f"ES-MAML job on task {j['task'].name} with seed "
                                  f"{j['seed']} failed: {r['error']}")
        return results

    def close(self) -> None:
        """Shut the worker pool down (it restarts on the next iteration)."""
        if self._pool is not None:
            self._pool.shutdown(cancel_futures=True)
            self._pool = None

    # -- one meta-iteration ------------------------------------------------------------------
    def run_iteration(self) -> dict:
        """One ES-MAML meta-iteration; returns its learning-curve row (also in ``history``)."""
        cfg = self.config
        t_start = time.perf_counter()
        m = cfg.meta_batch_size
        tasks = self.env.sample_tasks(m, self.task_rng)
        g = self.outer_rng.standard_normal((m, self.theta.size))
        seeds = self.outer_rng.integers(0, _SEED_BOUND, size=m)
        s = cfg.es_outer_sigma
        jobs = [self._job(self.theta + sign * s * g[j], tasks[j], seeds[j])
                for j in range(m) for sign in (1.0, -1.0)]
        t0 = time.perf_counter()
        res = self._run_jobs(jobs)
        t_jobs = time.perf_counter() - t0
        f = np.array([r["post"] for r in res]).reshape(m, 2)
        grad = (f[:, 0] - f[:, 1]) @ g / (2 * m * s)
        step = self._adam_step(grad)
        self.theta = self.theta + step
        self._write_theta()
        n_eps = sum(len(r["inner"]) + cfg.es_post_episodes for r in res)
        self.env_steps += n_eps
        self.wall_time += time.perf_counter() - t_start
        pre = float(np.mean([np.mean(r["inner"]) for r in res]))
        row = {"iteration": self.iteration, "episodes": self.env_steps,
               "wall_time": round(self.wall_time, 4), "pre_return": pre,
               "post_return": float(f.mean()), "post_gain": float(f.mean()) - pre,
               "grad_norm": float(np.linalg.norm(grad)),
               "step_norm": float(np.linalg.norm(step)),
               "nan_episodes": int(sum(r["nan"] for r in res)), "time_jobs": round(t_jobs, 4)}
        p = self.policy.params()
        if "context" in p:     # where the gait_context policy's start and basis stand
            row["context"] = [float(x) for x in p["context"].detach().reshape(-1)]
        if "context_basis" in p:
            row["basis_norm"] = float(p["context_basis"].detach().norm())
        self.iteration += 1
        self.history.append(row)
        return row

    def _adam_step(self, grad: np.ndarray) -> np.ndarray:
        """Adam's ascent step for ``grad`` (updates the moments)."""
        b1, b2 = ADAM_BETAS
        a = self.adam
        a["t"] += 1
        a["m"] = b1 * a["m"] + (1 - b1) * grad
        a["v"] = b2 * a["v"] + (1 - b2) * grad * grad
        mhat = a["m"] / (1 - b1 ** a["t"])
        vhat = a["v"] / (1 - b2 ** a["t"])
        return self.config.es_outer_lr * mhat / (np.sqrt(vhat) + ADAM_EPS)

    # -- evaluation --------------------------------------------------------------------------
    def evaluate(self) -> np.ndarray:
        """Mean-action return after 0..``eval_inner_steps`` ES steps on the fixed test tasks,
        ``(eval_inner_steps + 1, n_tasks)`` (same seeds every call); appends an
        ``eval_history`` row."""
        jobs = [self._job(self.theta, t, self._eval_seed + 1000 * i, measure=True)
                for i, t in enumerate(self.eval_tasks)]
        res = np.array([r["steps"] for r in self._run_jobs(jobs)]).T
        row = {"iteration": self.iteration, "env_steps": self.env_steps}
        row.update({f"return_step{j}": float(res[j].mean()) for j in range(res.shape[0])})
        self.eval_history.append(row)
        return res

    # -- training loop (RunLoop.train) -------------------------------------------------------
    def _train_finally(self) -> None:
        self.close()

    # -- persistence -------------------------------------------------------------------------
    def state_dict(self) -> dict:
        """JSON trainer state saved in checkpoints (the float64 outer vector and Adam's
        moments as exact float lists)."""
        return {"iteration": self.iteration, "env_steps": self.env_steps,
                "wall_time": self.wall_time, "best_return": self.best_return,
                "best_iteration": self.best_iteration, "algo": self.config.algo,
                "theta": self.theta.tolist(),
                "adam": {"m": self.adam["m"].tolist(), "v": self.adam["v"].tolist(),
                         "t": self.adam["t"]}}

    def save(self, name: str) -> Path:
        """Write ``checkpoints/<name>.safetensors`` (the policy's float32 parameters; the
        float64 outer vector and Adam's moments in the trainer state)."""
        return save_checkpoint(self.checkpoint_dir / f"{name}.safetensors", self.policy,
                               self.config, self.state_dict(),
                               {"task": self.task_rng, "outer": self.outer_rng})

    def _resume(self) -> None:
        ckpt = self._restore_run({"task": self.task_rng, "outer": self.outer_rng})
        path, st = ckpt.path, ckpt.state
        try:
            theta = np.array(st["theta"], dtype=np.float64)
            adam = {"m": np.array(st["adam"]["m"], dtype=np.float64),
                    "v": np.array(st["adam"]["v"], dtype=np.float64),
                    "t": int(st["adam"]["t"])}
        except (KeyError, TypeError, ValueError) as exc:
            raise CheckpointError(f"checkpoint {str(path)!r} has an incomplete ES-MAML state "
                                  f"({exc!r})") from None
        if theta.shape != self.theta.shape or adam["m"].shape != theta.shape \
                or adam["v"].shape != theta.shape:
            raise CheckpointError(f"checkpoint {str(path)!r}: its outer vector has "
                                  f"{theta.size} entries, es_outer_params here "
                                  f"{self.theta.size}")
        self.theta, self.adam = theta, adam
        self._write_theta()

    def __del__(self) -> None:  # pragma: no cover - best effort
        try:
            self.close()
        except Exception:
            pass
