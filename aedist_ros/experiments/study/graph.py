"""A job graph with a content-hash cache, run directly (in-process) or on Ray.

A :class:`Job` names a function (``"module:function"``), its JSON inputs and the jobs it
depends on. The function is called as ``fn(inputs, deps, ctx)`` with ``deps`` the results of
its dependencies (name -> result) and ``ctx`` a :class:`JobContext` (the work directory, for
checkpoints that let a long job resume); it returns a JSON-serialisable dict.

Cache
    A job's key is the SHA-256 of its function name, its inputs and its dependencies' keys
    (:func:`job_keys`), so it changes when anything upstream changes. A finished job's record
    (key, name, function, inputs, result, seconds, CPU seconds) is written atomically to
    ``<workdir>/jobs/<key>.json``; a run finds it there and skips the job, so an interrupted
    run, or another machine given the same work dir, resumes. The key covers inputs, not code:
    a change of what a job computes must change its inputs (e.g. a ``version`` field).

Failures
    A job that raises is retried once (``retries``); if it fails again its error and inputs are
    recorded (``GraphResult.failed``) and the rest of the graph goes on: jobs that need it are
    listed in ``GraphResult.skipped`` and never run (but for its ``optional`` ones).

Executors
    ``"direct"``: one after another in this process (no Ray; the reference for Ray's cost).
    ``"ray"``: each job a Ray task with its ``num_cpus`` declared; a local Ray
    (``ray.init(num_cpus=...)``, no dashboard) unless an address is given (``--address`` or
    ``RAY_ADDRESS``). An unreachable address raises :class:`GraphError` with one clear line.
    Both pass the run's ``context`` (paths, not hashed) to every job as ``ctx.extra``.

Progress: one line, ``jobs done / running / left`` with an estimate from the mean duration of
the finished jobs of each kind (the part of the name before the first ``/``).
"""
from __future__ import annotations

import hashlib
import importlib
import json
import math
import os
import resource
import socket
import sys
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Mapping, Optional, Sequence, TextIO

#: format tag of a cached job record
RECORD_FORMAT = "aedist_ros.study.job/1"
#: executors :func:`run_graph` accepts
EXECUTORS = ("direct", "ray")
#: how long a local Ray's raylet waits for its agents to register (ms); start-up aborted on
#: this project's machine at load average 25 with Ray's defaults
RAY_AGENT_TIMEOUT_MS = 600_000
NO_RAY = ("the ray executor needs the 'ray' package (pip install ray; it is in "
          "requirements.txt), or use --executor direct")


class GraphError(RuntimeError):
    """A user-facing error of the job graph (bad graph, unreachable cluster): one clear line."""


@dataclass(frozen=True)
class Job:
    """One node of the graph: ``func(inputs, deps, ctx)`` after the jobs named in ``deps``."""

    name: str
    func: str
    inputs: Mapping[str, Any]
    deps: Sequence[str] = ()
    num_cpus: float = 1.0
    needs_all: bool = True
    """False: run once every dependency has finished or failed, with the results there are
    (a report job that marks what is missing)."""
    optional: Sequence[str] = ()
    """Dependencies (also listed in ``deps``) whose failure does not block this job: it runs
    once they have finished or failed, without their results."""

    @property
    def kind(self) -> str:
        """The part of the name before the first '/' (groups jobs for the estimate)."""
        return self.name.split("/", 1)[0]


@dataclass
class JobContext:
    """What a job function may use besides its inputs: the run's work dir and its own key."""

    workdir: Path
    key: str
    num_cpus: float = 1.0
    """The CPUs the job declared (for how many worker processes it may start)."""
    extra: Mapping[str, Any] = field(default_factory=dict)
    """The run's ``context`` (:func:`run_graph`): settings that are not part of any key
    (output paths, logging)."""

    def scratch(self) -> Path:
        """``<workdir>/scratch/<key>``: the job's own directory (checkpoints), created."""
        p = Path(self.workdir) / "scratch" / self.key
        p.mkdir(parents=True, exist_ok=True)
        return p


@dataclass
class GraphResult:
    """What a run produced: results by job name, failures, skipped jobs and timings."""

    results: dict = field(default_factory=dict)
    records: dict = field(default_factory=dict)
    failed: dict = field(default_factory=dict)
    skipped: dict = field(default_factory=dict)
    cached: list = field(default_factory=list)
    wall_s: float = 0.0
    executor: str = "direct"
    num_cpus: float = 1.0
    startup_s: float = 0.0
    context: dict = field(default_factory=dict)
    on_result: Optional[Callable[[str, dict], None]] = None

    def summary(self) -> dict:
        """JSON summary: counts, failures (error, inputs), skipped, timing and CPU use."""
        ran = [r for n, r in self.records.items() if n not in self.cached]
        job_s = sum(r["seconds"] for r in ran)
        cpu_s = sum(r.get("cpu_seconds", 0.0) for r in ran)
        util = cpu_s / (self.wall_s * self.num_cpus) if self.wall_s > 0 else None
        return {"executor": self.executor, "num_cpus": self.num_cpus,
                "jobs": len(self.records) + len(self.failed) + len(self.skipped),
                "done": len(self.records), "cached": len(self.cached),
                "failed": {n: {k: f[k] for k in ("error", "inputs", "attempts")}
                           for n, f in self.failed.items()},
                "skipped": dict(self.skipped), "wall_s": self.wall_s,
                "startup_s": self.startup_s, "job_seconds": job_s, "job_cpu_seconds": cpu_s,
                "cpu_utilisation": util}


# -- keys and cache ----------------------------------------------------------------------------
def canonical(obj: Any) -> str:
    """Canonical JSON (sorted keys, no spaces) used for hashing."""
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), allow_nan=False)


def check_graph(jobs: Sequence[Job]) -> list:
    """Jobs in a dependency order; GraphError on duplicates, unknown deps or cycles."""
    by_name: dict = {}
    for j in jobs:
        if j.name in by_name:
            raise GraphError(f"two jobs are named {j.name!r}; job names must be unique")
        by_name[j.name] = j
    for j in jobs:
        for d in j.deps:
            if d not in by_name:
                raise GraphError(f"job {j.name!r} depends on {d!r}, which is not in the graph")
        for d in j.optional:
            if d not in j.deps:
                raise GraphError(f"job {j.name!r}: optional dependency {d!r} is not in its deps")
    order, state = [], {}

    def visit(name, path):
        if state.get(name) == 2:
            return
        if state.get(name) == 1:
            raise GraphError(f"the job graph has a cycle: {' -> '.join(path + [name])}")
        state[name] = 1
        for d in by_name[name].deps:
            visit(d, path + [name])
        state[name] = 2
        order.append(by_name[name])
    for j in jobs:
        visit(j.name, [])
    return order


def job_keys(jobs: Sequence[Job]) -> dict:
    """Content hash of every job: function, inputs and the keys of its dependencies."""
    keys: dict = {}
    for j in check_graph(jobs):
        doc = {"func": j.func, "inputs": j.inputs,
               "deps": {d: keys[d] for d in sorted(j.deps)}}
        keys[j.name] = hashlib.sha256(canonical(doc).encode()).hexdigest()[:32]
    return keys


def list_schedule(jobs: Sequence[Job], seconds: Mapping[str, float], cpus: float) -> float:
    """Makespan of greedy list scheduling of ``jobs`` with the given durations on ``cpus``
    CPUs, in dependency order, free of any scheduler cost: the wall time the same jobs take
    when called directly by an ideal scheduler (jobs without a duration take 0 s)."""
    import heapq
    order = check_graph(jobs)
    finish: dict = {}
    free = [0.0] * max(1, int(cpus))
    heapq.heapify(free)
    for j in sorted(order, key=lambda j: _depth(j, {x.name: x for x in order})):
        ready = max([finish[d] for d in j.deps], default=0.0)
        start = max(ready, heapq.heappop(free))
        finish[j.name] = start + float(seconds.get(j.name, 0.0))
        heapq.heappush(free, finish[j.name])
    return max(finish.values(), default=0.0)


def _depth(job: Job, by_name: Mapping[str, Job], memo: Optional[dict] = None) -> int:
    memo = {} if memo is None else memo
    if job.name not in memo:
        memo[job.name] = 1 + max((_depth(by_name[d], by_name, memo) for d in job.deps),
                                 default=-1)
    return memo[job.name]


def record_path(workdir: Path, key: str) -> Path:
    """Where the record of the job with ``key`` is cached."""
    return Path(workdir) / "jobs" / f"{key}.json"


def load_record(workdir: Path, key: str) -> Optional[dict]:
    """The cached record of ``key`` or None (a truncated or foreign file counts as absent)."""
    path = record_path(workdir, key)
    try:
        rec = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    if not isinstance(rec, dict) or rec.get("format") != RECORD_FORMAT \
            or rec.get("key") != key or "result" not in rec:
        return None
    return rec


def write_json_atomic(path: Path, obj: Any) -> None:
    """Write JSON to ``path`` through a temporary file and a rename (never half-written)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_text(json.dumps(obj, indent=1, allow_nan=False))
    os.replace(tmp, path)


def resolve(func: str) -> Callable:
    """The function named ``"package.module:function"``."""
    mod, _, name = func.partition(":")
    if not mod or not name:
        raise GraphError(f"job function {func!r} must be written 'package.module:function'")
    return getattr(importlib.import_module(mod), name)


def execute(func: str, inputs: Mapping[str, Any], deps: Mapping[str, Any], workdir: str,
            key: str, num_cpus: float = 1.0, extra: Optional[Mapping[str, Any]] = None
            ) -> dict:
    """Run one job and time it; used by both executors.

    CPU seconds are this process's (every thread) plus those of the child processes the job
    started and waited for (the sampler's worker processes, subprocesses): a job that spreads
    its work over processes is counted whole.
    """
    t0, c0 = time.perf_counter(), _cpu_seconds()
    deps = _resolve_deps(deps)
    ctx = JobContext(Path(workdir), key, float(num_cpus), dict(extra or {}))
    result = resolve(func)(dict(inputs), deps, ctx)
    if not isinstance(result, dict):
        raise TypeError(f"job function {func} returned {type(result).__name__}, not a dict")
    canonical(result)  # JSON-serialisable and finite, or raise here (inside the job)
    return {"result": result, "seconds": time.perf_counter() - t0,
            "cpu_seconds": _cpu_seconds() - c0}


def _cpu_seconds() -> float:
    """User + system CPU seconds of this process and its waited-for children so far."""
    child = resource.getrusage(resource.RUSAGE_CHILDREN)
    return time.process_time() + child.ru_utime + child.ru_stime


# -- progress ----------------------------------------------------------------------------------
class Progress:
    """The one-line progress display: done / running / left, failures and an estimate."""

    def __init__(self, jobs: Sequence[Job], num_cpus: float, stream: Optional[TextIO] = None,
                 min_interval: float = 5.0, label: str = "study") -> None:
        self.label = label
        self.kind_of = {j.name: j.kind for j in jobs}
        self.total = len(jobs)
        self.num_cpus = max(1.0, float(num_cpus))
        self.stream = stream
        self.min_interval = min_interval
        self.done = self.failed = self.cached = 0
        self.running: set = set()
        self.left: set = set(self.kind_of)
        self.durations: dict = {}
        self.t0 = time.perf_counter()
        self._last = -math.inf
        self._tty = bool(stream is not None and getattr(stream, "isatty", lambda: False)())

    def start(self, name: str) -> None:
        """A job was submitted."""
        self.running.add(name)
        self.show()

    def finish(self, name: str, seconds: Optional[float], ok: bool = True,
               cached: bool = False) -> None:
        """A job finished (or failed, or was found in the cache, or was skipped)."""
        self.running.discard(name)
        self.left.discard(name)
        if ok:
            self.done += 1
        else:
            self.failed += 1
        if cached:
            self.cached += 1
        elif seconds is not None and ok:
            self.durations.setdefault(self.kind_of[name], []).append(float(seconds))
        self.show()

    def estimate(self) -> Optional[float]:
        """Seconds left: per kind, the mean duration of its finished jobs times those left."""
        pending = list(self.left)
        if not pending:
            return 0.0
        every = [d for v in self.durations.values() for d in v]
        if not every:
            return None
        overall = sum(every) / len(every)
        work = 0.0
        for n in pending:
            ds = self.durations.get(self.kind_of[n])
            work += sum(ds) / len(ds) if ds else overall
        return work / self.num_cpus

    def line(self) -> str:
        """The progress line."""
        eta = self.estimate()
        eta_s = "?" if eta is None else _fmt_s(eta)
        waiting = len(self.left) - len(self.running)
        return (f"{self.label}: {self.done}/{self.total} done ({self.cached} cached), "
                f"{len(self.running)} running, {waiting} waiting, {self.failed} failed | "
                f"{_fmt_s(time.perf_counter() - self.t0)} elapsed, about {eta_s} left")

    def show(self, force: bool = False) -> None:
        """Print the line (at most every ``min_interval`` s unless on a terminal or forced)."""
        if self.stream is None:
            return
        now = time.perf_counter()
        if self._tty:
            self.stream.write("\r" + self.line().ljust(100))
            if force:
                self.stream.write("\n")
            self.stream.flush()
        elif force or now - self._last >= self.min_interval:
            self.stream.write(self.line() + "\n")
            self.stream.flush()
            self._last = now


def _fmt_s(s: float) -> str:
    s = int(round(s))
    return f"{s // 3600}h{s // 60 % 60:02d}m" if s >= 3600 else f"{s // 60}m{s % 60:02d}s"


# -- the run -------------------------------------------------------------------------------------
def _check_address(address: str, timeout: float = 5.0) -> None:
    """GraphError unless something listens at ``address`` (``host:port``, ``ray://`` allowed)."""
    if address == "auto":
        return
    hostport = address.split("://", 1)[-1].rstrip("/")
    host, sep, port = hostport.rpartition(":")
    if not sep or not port.isdigit():
        raise GraphError(f"Ray address {address!r} is not host:port (e.g. 10.0.0.5:6379 or "
                         "ray://10.0.0.5:10001); leave --address out for a local Ray")
    try:
        socket.create_connection((host, int(port)), timeout=timeout).close()
    except OSError as exc:
        raise GraphError(f"cannot reach the Ray cluster at {address!r} ({exc.strerror or exc}); "
                         "start it with 'ray start --head' there, or leave --address (and "
                         "RAY_ADDRESS) out for a local Ray") from None


def preflight(executor: str, address: Optional[str]) -> None:
    """GraphError (one line) where :func:`run_graph` would fail before any job would run."""
    if executor not in EXECUTORS:
        raise GraphError(f"unknown executor {executor!r}; allowed: {', '.join(EXECUTORS)}")
    if executor != "ray":
        if address:
            raise GraphError("--address (or RAY_ADDRESS) needs --executor ray")
        return
    import importlib.util
    if importlib.util.find_spec("ray") is None:
        raise GraphError(NO_RAY)
    if address:
        _check_address(address)


def _init_ray(address: Optional[str], num_cpus: Optional[int]):
    try:
        import ray
    except ImportError:
        raise GraphError(NO_RAY) from None
    if address:
        _check_address(address)
        try:
            ray.init(address=address, include_dashboard=False, log_to_driver=False,
                     configure_logging=False)
        except Exception as exc:  # noqa: BLE001 - ray raises many types here
            raise GraphError(f"cannot connect to the Ray cluster at {address!r}: "
                             f"{str(exc).splitlines()[0] if str(exc) else type(exc).__name__}")
    else:
        env = dict(os.environ)
        os.environ.pop("RAY_ADDRESS", None)
        # the raylet waits a fixed 15-30 s for its metrics agent (a Python process) to start;
        # on a loaded machine it starts later and Ray aborts: the study uses no Ray metrics
        os.environ.setdefault("RAY_enable_metrics_collection", "0")
        os.environ.setdefault("RAY_agent_register_timeout_ms", str(RAY_AGENT_TIMEOUT_MS))
        try:
            for attempt in (1, 2):
                try:
                    ray.init(num_cpus=num_cpus, include_dashboard=False, log_to_driver=False,
                             configure_logging=False)
                    break
                except Exception as exc:  # noqa: BLE001 - ray raises many types here
                    if attempt == 2:
                        raise GraphError(f"the local Ray did not start (twice): "
                                         f"{str(exc).splitlines()[0] if str(exc) else exc!r}")
        finally:
            os.environ.clear()
            os.environ.update(env)
    return ray


def run_graph(jobs: Sequence[Job], workdir, *, executor: str = "direct",
              address: Optional[str] = None, num_cpus: Optional[int] = None,
              retries: int = 1, progress: Optional[TextIO] = None,
              use_cache: bool = True, context: Optional[Mapping[str, Any]] = None,
              on_result: Optional[Callable[[str, dict], None]] = None,
              label: str = "study") -> GraphResult:
    """Run ``jobs`` (cached ones skipped); see the module docstring for cache and failures.

    ``context``: JSON settings every job sees as ``ctx.extra`` and that are not part of the
    keys; ``on_result(name, result)``: called here, in the driver, whenever a job finishes or
    is found in the cache; ``label``: the progress line's first word."""
    if executor not in EXECUTORS:
        raise GraphError(f"unknown executor {executor!r}; allowed: {', '.join(EXECUTORS)}")
    workdir = Path(workdir).resolve()
    order = check_graph(jobs)
    keys = job_keys(order)
    by_name = {j.name: j for j in order}
    t0 = time.perf_counter()
    ray = None
    if executor == "ray":
        ray = _init_ray(address, num_cpus)
        cpus = float(ray.cluster_resources().get("CPU", num_cpus or 1))
    else:
        cpus = 1.0
    out = GraphResult(executor=executor, num_cpus=cpus, startup_s=time.perf_counter() - t0)
    prog = Progress(order, cpus, progress, label=label)
    out.context = dict(context or {})
    out.on_result = on_result
    try:
        if ray is None:
            _run_direct(order, keys, workdir, retries, use_cache, out, prog)
        else:
            _run_ray(ray, order, keys, by_name, workdir, retries, use_cache, out, prog, cpus)
    finally:
        if ray is not None:
            ray.shutdown()
    out.wall_s = time.perf_counter() - t0
    prog.show(force=True)
    return out


def _blocked(job: Job, out: GraphResult) -> Optional[str]:
    if not job.needs_all:
        return None
    bad = [d for d in job.deps if d not in job.optional and (d in out.failed
                                                             or d in out.skipped)]
    return f"needs {', '.join(bad)}, which did not finish" if bad else None


def _store(job: Job, key: str, workdir: Path, rec: dict, attempts: int, out: GraphResult):
    record = {"format": RECORD_FORMAT, "key": key, "name": job.name, "func": job.func,
              "inputs": job.inputs, "deps": list(job.deps), "attempts": attempts,
              "seconds": rec["seconds"], "cpu_seconds": rec["cpu_seconds"],
              "result": rec["result"]}
    write_json_atomic(record_path(workdir, key), record)
    out.records[job.name] = record
    out.results[job.name] = rec["result"]
    if out.on_result is not None:
        out.on_result(job.name, rec["result"])


def _fail(job: Job, error: str, attempts: int, out: GraphResult) -> None:
    out.failed[job.name] = {"error": error, "inputs": job.inputs, "attempts": attempts}


def _from_cache(job, key, workdir, use_cache, out, prog) -> bool:
    rec = load_record(workdir, key) if use_cache else None
    if rec is None:
        return False
    out.records[job.name] = rec
    out.results[job.name] = rec["result"]
    out.cached.append(job.name)
    prog.finish(job.name, None, cached=True)
    if out.on_result is not None:
        out.on_result(job.name, rec["result"])
    return True


def _run_direct(order, keys, workdir, retries, use_cache, out, prog) -> None:
    for job in order:
        why = _blocked(job, out)
        if why:
            out.skipped[job.name] = why
            prog.finish(job.name, None, ok=False)
            continue
        key = keys[job.name]
        if _from_cache(job, key, workdir, use_cache, out, prog):
            continue
        deps = {d: out.results[d] for d in job.deps if d in out.results}
        prog.start(job.name)
        for attempt in range(1, retries + 2):
            try:
                rec = execute(job.func, job.inputs, deps, str(workdir), key, job.num_cpus,
                              out.context)
            except Exception as exc:  # noqa: BLE001 - a job's failure is data
                err = _error_line(exc)
                if attempt == retries + 1:
                    _fail(job, err, attempt, out)
                    prog.finish(job.name, None, ok=False)
                continue
            _store(job, key, workdir, rec, attempt, out)
            prog.finish(job.name, rec["seconds"])
            break


def _error_line(exc: BaseException) -> str:
    tb = traceback.extract_tb(exc.__traceback__)
    where = f" (at {Path(tb[-1].filename).name}:{tb[-1].lineno})" if tb else ""
    return f"{type(exc).__name__}: {exc}{where}"


def _run_ray(ray, order, keys, by_name, workdir, retries, use_cache, out, prog,
             cpus: float) -> None:
    # jobs are submitted while their CPUs fit the cluster's, so 'running' means running and
    # a retry does not queue behind every job that is ready
    remote = ray.remote(max_retries=0)(execute)
    refs: dict = {}          # job name -> ObjectRef of its result (deps pass through Ray)
    pending: dict = {}       # ObjectRef -> (job name, attempt)
    todo = list(order)

    def submit(job, attempt):
        deps = {d: refs[d] for d in job.deps if d in refs}
        ref = remote.options(num_cpus=job.num_cpus).remote(
            job.func, dict(job.inputs), deps, str(workdir), keys[job.name], job.num_cpus,
            out.context)
        pending[ref] = (job.name, attempt)
        if attempt == 1:
            prog.start(job.name)

    def busy():
        return sum(by_name[n].num_cpus for n, _ in pending.values())

    def ready(job):
        over = [d for d in job.deps if d in out.results or d in out.failed or d in out.skipped]
        if job.needs_all:
            return all(d in out.results or (d in job.optional and d in over) for d in job.deps)
        return len(over) == len(job.deps)

    while todo or pending:
        still = []
        for job in todo:
            why = _blocked(job, out)
            if why:
                out.skipped[job.name] = why
                prog.finish(job.name, None, ok=False)
            elif _from_cache(job, keys[job.name], workdir, use_cache, out, prog):
                refs[job.name] = ray.put(out.results[job.name])
            elif ready(job) and (not pending or busy() + job.num_cpus <= cpus):
                submit(job, 1)
            else:
                still.append(job)
        todo = still
        if not pending:
            continue
        done, _ = ray.wait(list(pending), num_returns=1)
        for ref in done:
            name, attempt = pending.pop(ref)
            job = by_name[name]
            try:
                rec = ray.get(ref)
            except Exception as exc:  # noqa: BLE001 - a job's failure is data
                cause = getattr(exc, "cause", None) or exc
                if attempt <= retries:
                    submit(job, attempt + 1)
                else:
                    _fail(job, _error_line(cause) if cause is not exc else
                          str(exc).strip().splitlines()[-1], attempt, out)
                    prog.finish(name, None, ok=False)
                continue
            _store(job, keys[name], workdir, rec, attempt, out)
            refs[name] = ray.put(rec["result"])
            prog.finish(name, rec["seconds"])


def _resolve_deps(deps: Mapping[str, Any]) -> dict:
    """Dependency results; ObjectRefs (nested in the dict, so Ray does not resolve them) are
    fetched here, on the worker."""
    names = [n for n, v in deps.items() if type(v).__name__ == "ObjectRef"]
    if not names:
        return dict(deps)
    import ray
    out = dict(deps)
    out.update(zip(names, ray.get([deps[n] for n in names])))
    return out


def main_error(exc: GraphError) -> int:
    """Print a GraphError as one line and return exit status 2."""
    print(f"study: error: {exc}", file=sys.stderr)
    return 2
