"""Step a batch of task environments on several cores: :class:`ParallelVectorEnv`.

The batch's ``num_envs`` environments are dealt to ``num_workers`` workers round-robin
(environment ``i`` belongs to worker ``i % num_workers``), or with ``own_share`` worker 0 gets
that fraction of them, spread over the index range (:func:`assign_envs`). Worker 0 is the
calling process itself; workers ``1 .. num_workers - 1`` are child processes (``python -m
aedist_ros.sim.parallel``: a fresh interpreter, no fork of a threaded parent, no re-import of
the caller's main module), each owning its environments for the life of the vector env.
Actions go to the workers and observations, rewards and flags come back through one shared
memory-mapped buffer; per step one short JSON message goes to each worker over a pipe and one
comes back (nothing is pickled). The GIL is never shared: each worker is a process.

Waiting is spin-then-block: beside every message, the sender bumps a sequence counter in the
shared buffer (after writing the message, so a bumped counter means the message is there),
and a receiver polls that counter for up to ``spin_us`` microseconds before it blocks in the
pipe read. A step's command and reply thus reach a worker that is still spinning without a
wake-up of a sleeping process (tens of microseconds on a virtual machine, per step, per
direction), while a worker left idle for longer (the policy forward, a TRPO step) sleeps in
the kernel and uses no CPU. The pipe stays the only channel that is waited on: a counter that
is never bumped (a dead worker) only ends the spin, and the blocking read then reports end of
file, so nothing can hang on a lost wake-up.

A step can also go in parts: :meth:`ParallelVectorEnv.step_send` starts envs ``lo .. hi - 1``
(the workers begin at once) and :meth:`ParallelVectorEnv.step_finish` steps this process's
share of the oldest part and waits for it, so a caller can compute one part's actions while
the workers step another (the pipelined :class:`~aedist_ros.learn.sampler.BatchSampler`).

Results do not depend on ``num_workers``: environment ``i`` is always built the same way,
gets reset seed ``seed + i`` (as :class:`~aedist_ros.sim.base.VectorTaskEnv`) and steps with
row ``i`` of the actions, so 1, 2 or 16 workers give bitwise identical observations and
rewards (tested).

Failures stop the vector env cleanly (every worker is shut down) and raise
:class:`WorkerError` naming the environment, its task and its reset seed:

* an environment that raises, or returns a non-finite observation or reward;
* a worker process that dies (killed, crashed): detected through its process sentinel, so
  the caller never waits on a dead worker.

Why processes and not threads: MuJoCo releases the GIL inside ``mj_step``, but every
environment step also runs Python (observations, reward terms) under the GIL; measured on
the project's machine threads gave less than processes (``benchmarks/RESULTS.md``).
"""
from __future__ import annotations

import collections
import json
import mmap
import os
import signal
import subprocess
import sys
import tempfile
import time
import traceback
from multiprocessing import connection
from typing import Any, Mapping, Optional, Sequence

import numpy as np

from aedist_ros.sim.base import Task, TaskEnv


class WorkerError(RuntimeError):
    """A sampler worker failed: an environment raised / went non-finite, or a worker died."""


def available_cores() -> int:
    """Cores this process may run on (its CPU affinity; ``os.cpu_count()`` without one)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):  # pragma: no cover - platforms without affinity
        return max(1, os.cpu_count() or 1)


def check_num_workers(value: Any, name: str = "num_workers") -> int:
    """``value`` as an int in ``[1, available_cores()]``, else ValueError naming the range."""
    cores = available_cores()
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) \
            or not 1 <= value <= cores:
        raise ValueError(f"{name} must be an integer in [1, {cores}] (this machine's cores), "
                         f"got {value!r}")
    return int(value)


def resolve_num_workers(value: Optional[int], name: str = "num_workers") -> int:
    """``None`` -> every available core; otherwise :func:`check_num_workers`."""
    return available_cores() if value is None else check_num_workers(value, name)


def assign_envs(n: int, workers: int, own_share: Optional[float] = None) -> list:
    """Env indices of each worker: round-robin (env ``i`` to worker ``i % workers``), or
    with ``own_share`` worker 0 (the calling process) gets that fraction of the envs, spread
    evenly over the index range (so every contiguous part of the batch is split in about that
    ratio), and the others share the rest round-robin. Every worker keeps at least one env."""
    if own_share is None or workers == 1:
        return [np.arange(k, n, workers) for k in range(workers)]
    i = np.arange(n)
    own = np.floor((i + 1) * own_share) > np.floor(i * own_share)
    others = np.flatnonzero(~own)
    if len(others) < workers - 1 or not own.any():
        return [np.arange(k, n, workers) for k in range(workers)]
    return [np.flatnonzero(own)] + [others[k::workers - 1] for k in range(workers - 1)]


def _make_envs(entry: str, family: str, env_kwargs: Mapping[str, Any], count: int):
    import importlib
    module, cls_name = entry.split(":")
    cls = getattr(importlib.import_module(module), cls_name)
    return [cls(family=family, **dict(env_kwargs)) for _ in range(count)]


class _Slice:
    """The environments of one worker and its views of the shared buffers."""

    def __init__(self, envs: Sequence[TaskEnv], index: np.ndarray, bufs: dict) -> None:
        self.envs = list(envs)
        self.index = index
        self.bufs = bufs
        self.seeds: list[Optional[int]] = [None] * len(self.envs)
        self.t = 0
        # per env, bound once: its index, its step_into and its rows of the action and
        # observation buffers (views: no array is built on the step path)
        self._rows = [(k, int(i), env.step_into, bufs["act"][i], bufs["obs"][i])
                      for k, (env, i) in enumerate(zip(self.envs, self.index))]

    def set_tasks(self, tasks: Sequence[Task]) -> None:
        for env, task in zip(self.envs, tasks):
            env.set_task(task)

    def reset(self, seed: Optional[int], start: Optional[Sequence[bool]] = None) -> None:
        """Reset this worker's envs (env ``i`` with seed ``seed + i``); with ``start`` (one
        flag per env of the whole vector env) an env whose flag is False is not reset: it
        sits this episode out (inactive from the start, zero observation, never stepped)."""
        obs, active = self.bufs["obs"], self.bufs["active"]
        for k, (i, env) in enumerate(zip(self.index, self.envs)):
            if start is not None and not start[int(i)]:
                self.seeds[k] = None
                obs[i] = 0.0
                active[i] = 0
                continue
            s = None if seed is None else int(seed) + int(i)
            self.seeds[k] = s
            o, _ = env.reset(seed=s)
            obs[i] = o
            active[i] = 1
        self.t = 0

    def step(self, lo: int = 0, hi: Optional[int] = None) -> None:
        """Step this worker's envs with index in ``[lo, hi)`` (default: all); a step that
        starts at env 0 begins the next time step (error messages count those)."""
        b = self.bufs
        rew, term, trunc, active = b["rew"], b["term"], b["trunc"], b["active"]
        if lo <= 0:
            self.t += 1
        t = self.t - 1
        k0, k1 = 0, len(self._rows)
        if lo > 0 or hi is not None:
            k0 = int(np.searchsorted(self.index, lo))
            k1 = k1 if hi is None else int(np.searchsorted(self.index, hi))
        idx = self.index[k0:k1]
        alive = active[idx].tolist()
        for (k, i, step_into, a_row, o_row), on in zip(self._rows[k0:k1], alive):
            if not on:
                rew[i] = 0.0
                term[i] = 1
                trunc[i] = 0
                continue
            try:
                r, te, tr = step_into(a_row, o_row)
            except Exception as exc:  # noqa: BLE001 - reported with the env and its seed
                raise _EnvFailure(k, t, f"{type(exc).__name__}: {exc}") from None
            rew[i] = r
            term[i] = te
            trunc[i] = tr
            if te or tr:
                active[i] = 0
        obs = b["obs"]
        # one vectorised finiteness check per step; the culprit is looked up only on failure
        if not (np.isfinite(obs[idx]).all() and np.isfinite(rew[idx]).all()):
            bad = ~(np.isfinite(obs[idx]).all(axis=1) & np.isfinite(rew[idx]))
            k = k0 + int(np.flatnonzero(bad)[0])
            i = int(self.index[k])
            raise _EnvFailure(k, t, "returned a non-finite observation or reward "
                                    f"(reward {rew[i]!r}, "
                                    f"{int((~np.isfinite(obs[i])).sum())} non-finite "
                                    "observation entries)")

    def describe(self, k: int) -> str:
        env = self.envs[k]
        return (f"env {int(self.index[k])} (task {env.task.name}, reset seed "
                f"{self.seeds[k]})")


class _EnvFailure(Exception):
    def __init__(self, k: int, t: int, what: str) -> None:
        super().__init__(what)
        self.k, self.t, self.what = k, t, what


_DTYPES = {"seq": np.int64, "act": np.float64, "obs": np.float64, "rew": np.float64,
           "term": np.uint8, "trunc": np.uint8, "active": np.uint8}
#: ``seq[k, CMD]``: commands the parent has written to worker ``k``; ``seq[k, REPLY]``:
#: replies worker ``k`` has written (each on its own 64-byte cache line)
_CMD, _REPLY = 0, 8


def _layout(n: int, obs_dim: int, act_dim: int, workers: int = 1) -> tuple[dict, int]:
    """Byte offsets and shapes of the shared buffers; returns ``(layout, total bytes)``."""
    shapes = {"seq": (workers, 16), "act": (n, act_dim), "obs": (n, obs_dim), "rew": (n,),
              "term": (n,), "trunc": (n,), "active": (n,)}
    out, off = {}, 0
    for k, dtype in _DTYPES.items():
        size = int(np.prod(shapes[k])) * np.dtype(dtype).itemsize
        out[k] = (off, shapes[k], dtype)
        off += -(-size // 64) * 64
    return out, max(off, 64)


def _views(buf, n: int, obs_dim: int, act_dim: int, workers: int = 1) -> dict:
    layout, _ = _layout(n, obs_dim, act_dim, workers)
    return {k: np.ndarray(shape, dtype=dtype, buffer=buf, offset=off)
            for k, (off, shape, dtype) in layout.items()}


#: default bound of the spin before a blocking wait (microseconds)
SPIN_US = 200.0


_yield = getattr(os, "sched_yield", lambda: None)


def _spin(seq: np.ndarray, k: int, col: int, target: int, spin_s: float) -> None:
    """Poll ``seq[k, col]`` until it reaches ``target`` or ``spin_s`` seconds have passed.

    Every poll yields the CPU (``sched_yield``): on an idle core that returns at once, on an
    oversubscribed machine it lets the process being waited for run instead of the spinner."""
    if spin_s <= 0.0 or seq[k, col] >= target:
        return
    clock = time.perf_counter
    end = clock() + spin_s
    while seq[k, col] < target and clock() < end:
        _yield()


def _send(conn: connection.Connection, msg: Any) -> None:
    conn.send_bytes(json.dumps(msg).encode())


def _recv(conn: connection.Connection) -> Any:
    return json.loads(conn.recv_bytes().decode())


def worker_main(argv: Optional[Sequence[str]] = None) -> None:  # pragma: no cover - child
    """Entry point of a worker process: ``python -m aedist_ros.sim.parallel RFD WFD``.

    Reads its set-up (JSON) from the command pipe, builds its environments, maps the shared
    buffer file and answers one message per command until 'close' or end of file.
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)   # the parent shuts workers down
    args = list(sys.argv[1:] if argv is None else argv)
    rconn = connection.Connection(int(args[0]), writable=False)
    wconn = connection.Connection(int(args[1]), readable=False)
    try:
        cfg = _recv(rconn)
        n, d, a, w, k = cfg["n"], cfg["obs_dim"], cfg["act_dim"], cfg["workers"], cfg["k"]
        spin_s = float(cfg["spin_us"]) * 1e-6
        with open(cfg["buffer"], "r+b") as fh:
            buf = mmap.mmap(fh.fileno(), _layout(n, d, a, w)[1])
        envs = _make_envs(cfg["entry"], cfg["family"], cfg["env_kwargs"], len(cfg["index"]))
        views = _views(buf, n, d, a, w)
        seq = views["seq"]
        sl = _Slice(envs, np.asarray(cfg["index"], dtype=np.int64), views)
        _send(wconn, ["ready"])
    except Exception as exc:  # noqa: BLE001 - reported by the parent
        _send(wconn, ["error", None, f"could not build its environments: "
                                     f"{type(exc).__name__}: {exc}"])
        return
    received = 0

    def reply(msg: Any) -> None:
        _send(wconn, msg)
        seq[k, _REPLY] = received       # after the message: a bumped counter means it is there

    while True:
        _spin(seq, k, _CMD, received + 1, spin_s)
        try:
            msg = _recv(rconn)
        except (EOFError, OSError):
            return
        received += 1
        cmd = msg[0]
        try:
            if cmd == "step":
                sl.step(*msg[1:])
            elif cmd == "reset":
                sl.reset(*msg[1:])
            elif cmd == "tasks":
                sl.set_tasks([Task.from_dict(t) for t in msg[1]])
            elif cmd == "close":
                for env in sl.envs:
                    env.close()
                reply(["ok"])
                return
            reply(["ok"])
        except _EnvFailure as f:
            reply(["error", f.k, f"{sl.describe(f.k)} at step {f.t}: {f.what}"])
        except Exception as exc:  # noqa: BLE001 - one line to the parent, details to stderr
            traceback.print_exc()
            reply(["error", None, f"{cmd} failed: {type(exc).__name__}: {exc}"])


class _Worker:
    """Parent-side handle of one worker process."""

    def __init__(self, k: int, cfg: dict, seq: np.ndarray) -> None:
        c_read, p_write = os.pipe()     # parent -> child commands
        p_read, c_write = os.pipe()     # child -> parent replies
        env = dict(os.environ, OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1",
                   MKL_NUM_THREADS="1")
        try:
            self.proc = subprocess.Popen(
                [sys.executable, "-m", "aedist_ros.sim.parallel", str(c_read), str(c_write)],
                pass_fds=(c_read, c_write), env=env, stdin=subprocess.DEVNULL)
        finally:
            os.close(c_read)
            os.close(c_write)
        self.k = k
        self.seq = seq
        self.sent = 0                   # commands written (the set-up message not counted)
        self.replied = -1               # replies read (the 'ready' message is reply 0)
        self.send_conn = connection.Connection(p_write, readable=False)
        self.recv_conn = connection.Connection(p_read, writable=False)
        _send(self.send_conn, cfg)

    @property
    def pid(self) -> int:
        return self.proc.pid

    def send(self, msg: Any) -> None:
        try:
            _send(self.send_conn, msg)
        except (BrokenPipeError, OSError):
            pass                        # a dead worker: its reply channel reports it
        self.sent += 1
        self.seq[self.k, _CMD] = self.sent    # after the message: the worker may read it now

    def exit_status(self) -> str:
        try:
            code = self.proc.wait(timeout=2.0)
        except subprocess.TimeoutExpired:
            return "no reply, still running"
        return f"killed by signal {-code}" if code < 0 else f"exit code {code}"

    def stop(self) -> None:
        if self.proc.poll() is None:
            self.send(["close"])
            try:
                self.proc.wait(timeout=5.0)
            except subprocess.TimeoutExpired:
                self.proc.terminate()
                try:
                    self.proc.wait(timeout=5.0)
                except subprocess.TimeoutExpired:  # pragma: no cover - ignores SIGTERM
                    self.proc.kill()
                    self.proc.wait()
        self.send_conn.close()
        self.recv_conn.close()


class ParallelVectorEnv:
    """:class:`~aedist_ros.sim.base.VectorTaskEnv`'s interface, stepped by several workers.

    Parameters
    ----------
    entry:
        ``"module:Class"`` of the environment (see :data:`aedist_ros.sim.FAMILIES`).
    family:
        Task family passed to the constructor.
    env_kwargs:
        Constructor keyword arguments (JSON-serialisable: they are sent to the workers).
    num_envs:
        Batch size.
    num_workers:
        Workers, 1 .. :func:`available_cores` (1: everything in the calling process); more
        workers than environments are not started.
    spin_us:
        How long a waiting side polls the shared sequence counter before it blocks in the
        pipe read (microseconds, default :data:`SPIN_US`; 0: always block). Only speed
        depends on it.

    ``step`` returns ``obs, rewards, terminated, truncated, {}`` (reward terms are not
    gathered). After a :class:`WorkerError` the vector env is closed.
    """

    def __init__(self, entry: str, family: str, env_kwargs: Optional[Mapping[str, Any]],
                 num_envs: int, num_workers: int = 1, spin_us: float = SPIN_US,
                 own_share: Optional[float] = None) -> None:
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) \
                or num_envs < 1:
            raise ValueError(f"num_envs must be a positive integer, got {num_envs!r}")
        num_workers = check_num_workers(num_workers)
        if isinstance(spin_us, bool) or not isinstance(spin_us, (int, float, np.number)) \
                or not 0.0 <= float(spin_us) <= 1e5:
            raise ValueError(f"spin_us must be a number in [0, 100000], got {spin_us!r}")
        if own_share is not None and (isinstance(own_share, bool) or not isinstance(
                own_share, (int, float, np.number)) or not 0.0 < float(own_share) <= 1.0):
            raise ValueError(f"own_share must be a number in (0, 1] or None, got {own_share!r}")
        self.spin_s = float(spin_us) * 1e-6
        self.num_envs = n = int(num_envs)
        self.num_workers = w = min(num_workers, n)
        self.entry, self.family = entry, family
        self.env_kwargs = dict(env_kwargs or {})
        self._closed = False
        self._error: Optional[str] = None
        self.workers: list[_Worker] = []
        self._index = assign_envs(n, w, own_share)
        self._pending: collections.deque = collections.deque()
        envs = _make_envs(entry, family, self.env_kwargs, len(self._index[0]))
        first = envs[0]
        self.single_observation_space = first.observation_space
        self.single_action_space = first.action_space
        self.obs_dim = d = int(np.prod(first.observation_space.shape))
        self.act_dim = a = int(np.prod(first.action_space.shape))
        self.obs_names = first.obs_names
        self.action_names = first.action_names
        size = _layout(n, d, a, w)[1]
        self._path: Optional[str] = None
        if w > 1:
            shm_dir = "/dev/shm" if os.path.isdir("/dev/shm") else None
            fd, self._path = tempfile.mkstemp(prefix="aedist-sampler-", dir=shm_dir)
            try:
                os.ftruncate(fd, size)
                self._buf = mmap.mmap(fd, size)
            finally:
                os.close(fd)            # the mapping stays valid
        else:
            self._buf = bytearray(size)
        self._b = _views(self._buf, n, d, a, w)
        self._own = _Slice(envs, self._index[0], self._b)
        self._tasks: list[Optional[Task]] = [None] * n
        for i, env in zip(self._index[0], envs):
            self._tasks[int(i)] = env.task
        self._seed: Optional[int] = None
        try:
            for k in range(1, w):
                cfg = {"n": n, "obs_dim": d, "act_dim": a, "workers": w, "k": k,
                       "spin_us": float(spin_us), "buffer": self._path, "entry": entry,
                       "family": family, "env_kwargs": self.env_kwargs,
                       "index": self._index[k].tolist()}
                self.workers.append(_Worker(k, cfg, self._b["seq"]))
        except Exception:
            self.close()
            raise
        try:
            self._gather("start")
        finally:
            self._unlink()              # every worker has mapped it (or failed): no file left

    def _unlink(self) -> None:
        if self._path is not None:
            try:
                os.unlink(self._path)
            except FileNotFoundError:
                pass
            self._path = None

    # -- VectorTaskEnv interface -------------------------------------------------------------
    @property
    def active(self) -> np.ndarray:
        """Which environments are still running their episode (copy)."""
        return self._b["active"].astype(bool)

    @property
    def tasks(self) -> list[Optional[Task]]:
        """The task of each environment (None before :meth:`set_tasks` for remote ones)."""
        return list(self._tasks)

    def set_tasks(self, tasks: Sequence[Task]) -> None:
        """Give environment ``i`` task ``tasks[i]`` (exactly ``num_envs`` tasks)."""
        self._check_idle()
        tasks = list(tasks)
        if len(tasks) != self.num_envs:
            raise ValueError(f"set_tasks needs exactly {self.num_envs} tasks, got {len(tasks)}")
        self._own.set_tasks([tasks[i] for i in self._index[0]])  # validates first
        for wk in self.workers:
            wk.send(["tasks", [tasks[i].to_dict() for i in self._index[wk.k]]])
        self._gather("set_tasks")
        self._tasks = tasks

    def reset(self, seed: Optional[int] = None, start: Optional[Sequence[bool]] = None
              ) -> np.ndarray:
        """Reset every environment (env ``i`` gets seed ``seed + i``); returns (n, obs_dim).

        ``start``: one flag per environment; those whose flag is False are not reset and sit
        the episode out (inactive from the start, observation rows of zeros, never stepped:
        they cost nothing), so one vector env serves batches smaller than itself."""
        self._check_idle()
        self._seed = None if seed is None else int(seed)
        flags = None
        if start is not None:
            flags = [bool(f) for f in np.asarray(start, dtype=bool).reshape(-1)]
            if len(flags) != self.num_envs:
                raise ValueError(f"start needs one flag per environment ({self.num_envs}), "
                                 f"got {len(flags)}")
        msg = ["reset", self._seed] if flags is None else ["reset", self._seed, flags]
        for wk in self.workers:
            wk.send(msg)
        self._run_own(self._own.reset, self._seed, flags)
        self._gather("reset")
        return self._b["obs"].copy()

    def step(self, actions: np.ndarray):
        """Step active environments; see :meth:`VectorTaskEnv.step` (no reward-term infos)."""
        self.step_send(actions)
        return self.step_finish() + ({},)

    def step_send(self, actions: np.ndarray, lo: int = 0, hi: Optional[int] = None) -> None:
        """Start stepping envs ``lo .. hi - 1`` (default: all) with ``actions`` (their rows):
        the worker processes begin at once; this process steps its own share of them in the
        matching :meth:`step_finish`. Several parts may be in flight (finished in the order
        sent), so the caller can compute one part's actions while the workers step another:
        the same steps as :meth:`step` on every env, only the overlap differs."""
        self._check_open()
        hi = self.num_envs if hi is None else int(hi)
        lo = int(lo)
        if not 0 <= lo < hi <= self.num_envs:
            raise ValueError(f"env range [{lo}, {hi}) is not within [0, {self.num_envs})")
        if any(p_lo < hi and lo < p_hi for p_lo, p_hi in self._pending):
            raise ValueError(f"envs [{lo}, {hi}) overlap a part still being stepped")
        actions = np.asarray(actions, dtype=np.float64)
        expect = (hi - lo, self.act_dim)
        if actions.shape != expect:
            raise ValueError(f"actions must have shape {expect}, got {actions.shape}")
        self._b["act"][lo:hi] = actions
        msg = ["step"] if (lo, hi) == (0, self.num_envs) else ["step", lo, hi]
        for wk in self.workers:
            wk.send(msg)
        self._pending.append((lo, hi))

    def step_finish(self):
        """Finish the oldest part :meth:`step_send` started: step this process's envs of it,
        wait for the workers; returns that part's ``obs, rewards, terminated, truncated``."""
        self._check_open()
        if not self._pending:
            raise RuntimeError("step_finish without a part in flight; call step_send first")
        lo, hi = self._pending.popleft()
        t0 = time.perf_counter()
        self._run_own(self._own.step, lo, hi)
        # the others stepped about as many envs as this process: while the spin is on, wait
        # for them a quarter of this process's own step longer before blocking
        extra = 0.25 * (time.perf_counter() - t0) if self.spin_s > 0.0 else 0.0
        self._gather("step", extra_s=extra)
        b = self._b
        return (b["obs"][lo:hi].copy(), b["rew"][lo:hi].copy(), b["term"][lo:hi].astype(bool),
                b["trunc"][lo:hi].astype(bool))

    def close(self) -> None:
        """Shut the workers down (idempotent) and close the local environments."""
        if self._closed:
            return
        self._closed = True
        for wk in self.workers:
            wk.stop()
        for env in self._own.envs:
            env.close()
        self._unlink()

    def __del__(self) -> None:  # pragma: no cover - best effort at interpreter exit
        try:
            self.close()
        except Exception:  # noqa: BLE001
            pass

    # -- internals ---------------------------------------------------------------------------
    @property
    def in_flight(self) -> int:
        """Parts :meth:`step_send` started that :meth:`step_finish` has not finished."""
        return len(self._pending)

    def drain(self) -> None:
        """Finish every part in flight, discarding its results (after an error of the
        caller's own between :meth:`step_send` and :meth:`step_finish`)."""
        while self._pending and not self._closed:
            self.step_finish()

    def _check_idle(self) -> None:
        self._check_open()
        if self._pending:
            raise RuntimeError("a step is still in flight; call step_finish first")

    def _check_open(self) -> None:
        if self._closed:
            why = f" after a worker failure: {self._error}" if self._error else ""
            raise WorkerError(f"this vector env is closed{why}")

    def _run_own(self, fn, *args) -> None:
        try:
            fn(*args)
        except _EnvFailure as f:
            self._fail(f"worker 0 (this process): {self._own.describe(f.k)} at step {f.t}: "
                       f"{f.what}")

    def _fail(self, msg: str, drain: bool = True) -> None:
        # drain the other workers' replies first so none is left mid-message, then stop all
        try:
            if drain:
                self._gather("stop", raise_errors=False, drain=True)
        finally:
            self._error = msg
            self.close()
        raise WorkerError(msg)

    def _describe_worker(self, k: int) -> str:
        idx = self._index[k]
        seeds = "unset" if self._seed is None else \
            f"{self._seed + int(idx[0])}..{self._seed + int(idx[-1])} (seed + env index)"
        uniform = len(idx) < 2 or bool((np.diff(idx) == self.num_workers).all())
        span = f"envs {int(idx[0])}..{int(idx[-1])} step {self.num_workers}" if uniform else \
            f"{len(idx)} envs in {int(idx[0])}..{int(idx[-1])}"
        tasks = sorted({t.name for t in (self._tasks[int(i)] for i in idx) if t is not None})
        shown = ", ".join(tasks[:3]) + (f" and {len(tasks) - 3} more" if len(tasks) > 3 else "")
        return (f"worker {k} (pid {self.workers[k - 1].pid}; {span}; tasks "
                f"{shown or 'unset'}; reset seeds {seeds})")

    def _gather(self, what: str, raise_errors: bool = True, extra_s: float = 0.0,
                drain: bool = False) -> None:
        """Wait for one reply from every worker; a dead worker or an error is fatal.

        The replies are read in worker order (all are needed; no selector per step), each
        after a bounded spin on its reply counter (one budget of ``spin_us`` plus
        ``extra_s`` seconds for all). A worker that dies closes its reply pipe, so reading
        it ends at once (end of file): a dead worker never leaves the caller waiting.
        """
        errors: list[str] = []
        seq = self._b["seq"]
        end = time.perf_counter() + self.spin_s + extra_s
        for wk in self.workers:
            # one reply (the next one due), or with ``drain`` every reply still due
            for _ in range(wk.sent - wk.replied if drain else 1):
                _spin(seq, wk.k, _REPLY, wk.replied + 1, end - time.perf_counter())
                wk.replied += 1
                try:
                    msg = _recv(wk.recv_conn)
                except (EOFError, OSError, ValueError):
                    errors.append(f"{self._describe_worker(wk.k)} died "
                                  f"({wk.exit_status()}) during {what}")
                    break
                if msg[0] == "error":
                    errors.append(f"worker {wk.k}: {msg[2]}")
        if errors and raise_errors:
            self._fail("; ".join(errors), drain=False)


if __name__ == "__main__":  # pragma: no cover - the worker process
    worker_main()
