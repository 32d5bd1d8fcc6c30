"""Shared helpers for tests (and benchmarks) that run over real DDS.

* An isolated ROS graph per test run: a ``ROS_DOMAIN_ID`` in 1..101 claimed with a lock file
  (so parallel runs on one host never share a domain), discovery kept on this host
  (``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``) and Fast DDS as the RMW. Importing this module
  sets these variables in ``os.environ``, so in-process rclpy and spawned processes agree.
* :func:`spawn`: start a console script of this virtualenv as its own process, stdout/stderr
  captured to files, with a clean stop (SIGINT, wait, then SIGKILL).
* :func:`wait_for`: poll a condition until a deadline.
* :class:`InProcessGraph` / :func:`ros_graph`: a fresh rclpy ``Context`` with its own executor
  spinning in a background thread, for test-side publishers and subscribers.
* :func:`write_transition_bag`: a synthetic bag of transitions (and a sim task list) of any
  size, for replay tests and the replay-loss evidence run.
"""
from __future__ import annotations

import contextlib
import fcntl
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
from typing import Any, Callable, Optional

#: domain ids handed out to test runs (Fast DDS' port formula allows up to 232)
DOMAIN_RANGE = range(1, 102)
_LOCK_DIR = os.path.join(tempfile.gettempdir(), "aedist_ros_test_domains")
_lock_handle = None


def _claim_domain_id() -> int:
    """Claim a domain id for this process: start from one derived from the pid and take the
    first whose lock file no other live process holds (the lock dies with the process)."""
    global _lock_handle
    if _lock_handle is not None:
        return int(os.environ["ROS_DOMAIN_ID"])
    os.makedirs(_LOCK_DIR, exist_ok=True)
    n = len(DOMAIN_RANGE)
    start = os.getpid() % n
    for k in range(n):
        domain = DOMAIN_RANGE[(start + k) % n]
        handle = open(os.path.join(_LOCK_DIR, f"{domain}.lock"), "w")
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            handle.close()
            continue
        _lock_handle = handle
        return domain
    raise RuntimeError(f"every ROS domain id in {DOMAIN_RANGE.start}..{DOMAIN_RANGE.stop - 1} "
                       f"is held by another test run (lock files in {_LOCK_DIR})")


DOMAIN_ID = _claim_domain_id()
ROS_ENV = {
    "ROS_DOMAIN_ID": str(DOMAIN_ID),
    "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST",
    "RMW_IMPLEMENTATION": "rmw_fastrtps_cpp",
}
os.environ.update(ROS_ENV)
os.environ.pop("ROS_LOCALHOST_ONLY", None)  # deprecated; conflicts with the range above
os.environ.pop("ROS_STATIC_PEERS", None)

#: the virtualenv's bin directory (console scripts live beside the interpreter)
BIN_DIR = os.path.dirname(sys.executable)


def ros_env(**extra: str) -> dict:
    """Environment for a node subprocess: this one plus the isolated-graph variables."""
    env = dict(os.environ)
    env.update(ROS_ENV)
    env.setdefault("AMENT_PREFIX_PATH", sys.prefix)
    env["PYTHONUNBUFFERED"] = "1"
    env["RCUTILS_COLORIZED_OUTPUT"] = "0"
    env.update({k: str(v) for k, v in extra.items()})
    return env


def exe_path(exe: str) -> str:
    """Path of console script ``exe`` of this virtualenv (FileNotFoundError if absent)."""
    path = os.path.join(BIN_DIR, exe)
    if not os.path.isfile(path):
        raise FileNotFoundError(f"console script {exe!r} not found in {BIN_DIR}; install the "
                                "package into the venv (pip install -e .)")
    return path


class Proc:
    """A spawned node process with its output captured to ``<log_dir>/<name>.out|.err``."""

    def __init__(self, argv: list, log_dir: str, name: str, env: dict, cwd: Optional[str]):
        self.argv, self.name = argv, name
        self.stdout_path = os.path.join(log_dir, f"{name}.out")
        self.stderr_path = os.path.join(log_dir, f"{name}.err")
        self._out = open(self.stdout_path, "wb")
        self._err = open(self.stderr_path, "wb")
        self.popen = subprocess.Popen(argv, stdout=self._out, stderr=self._err, env=env,
                                      cwd=cwd, stdin=subprocess.DEVNULL,
                                      start_new_session=True)
        self.pid = self.popen.pid

    # -- output -----------------------------------------------------------------------------
    def stdout(self) -> str:
        """Everything the process wrote to stdout so far."""
        if not self._out.closed:
            self._out.flush()
        with open(self.stdout_path, encoding="utf-8", errors="replace") as f:
            return f.read()

    def stderr(self) -> str:
        """Everything the process wrote to stderr so far."""
        if not self._err.closed:
            self._err.flush()
        with open(self.stderr_path, encoding="utf-8", errors="replace") as f:
            return f.read()

    def output(self) -> str:
        """stdout and stderr, labelled (for assertion messages)."""
        return f"--- {self.name} stdout ---\n{self.stdout()}\n--- {self.name} stderr ---\n" \
               f"{self.stderr()}"

    # -- lifetime ---------------------------------------------------------------------------
    def poll(self) -> Optional[int]:
        """The exit code, or None while running."""
        return self.popen.poll()

    def wait(self, timeout: float) -> int:
        """Wait for exit (subprocess.TimeoutExpired after ``timeout`` s); the exit code."""
        try:
            return self.popen.wait(timeout)
        finally:
            if self.popen.returncode is not None:
                self._close_files()

    def signal(self, sig: int) -> None:
        """Send ``sig`` to the process (not to its group: only what we started)."""
        if self.popen.poll() is None:
            self.popen.send_signal(sig)

    def kill(self) -> int:
        """SIGKILL and reap; the exit code (-9)."""
        self.signal(signal.SIGKILL)
        return self.wait(10)

    def stop(self, timeout: float = 10.0) -> int:
        """Clean stop: SIGINT, wait up to ``timeout`` s, then SIGKILL. The exit code."""
        if self.popen.poll() is None:
            self.signal(signal.SIGINT)
            try:
                return self.wait(timeout)
            except subprocess.TimeoutExpired:
                return self.kill()
        return self.wait(1)

    def _close_files(self) -> None:
        for f in (self._out, self._err):
            if not f.closed:
                f.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.stop()


def spawn(exe: str, *args: str, log_dir: Optional[str] = None, env: Optional[dict] = None,
          cwd: Optional[str] = None, name: Optional[str] = None) -> Proc:
    """Start console script ``exe`` of this venv with ``args`` (e.g. ``'--ros-args', ...``).

    ``env`` defaults to :func:`ros_env`; output goes to files in ``log_dir`` (a new temporary
    directory by default).
    """
    log_dir = log_dir or tempfile.mkdtemp(prefix=f"{exe}_")
    return Proc([exe_path(exe), *map(str, args)], log_dir, name or exe,
                env if env is not None else ros_env(), cwd)


def run_exe(exe: str, *args: str, timeout: float = 30.0, env: Optional[dict] = None,
            cwd: Optional[str] = None) -> subprocess.CompletedProcess:
    """Run console script ``exe`` to completion (text output captured)."""
    return subprocess.run([exe_path(exe), *map(str, args)], capture_output=True, text=True,
                          timeout=timeout, env=env if env is not None else ros_env(), cwd=cwd,
                          stdin=subprocess.DEVNULL)


def wait_for(predicate: Callable[[], Any], timeout: float, interval: float = 0.05,
             what: str = "condition") -> Any:
    """Poll ``predicate`` until it returns a truthy value (returned) or ``timeout`` s pass
    (AssertionError naming ``what``)."""
    deadline = time.monotonic() + timeout
    while True:
        value = predicate()
        if value:
            return value
        if time.monotonic() >= deadline:
            raise AssertionError(f"timed out after {timeout:.1f} s waiting for {what}")
        time.sleep(interval)


class InProcessGraph:
    """A fresh rclpy context on this run's domain with a background executor thread.

    Nodes made with :meth:`node` are spun by the thread; create publishers/subscriptions on
    them from the test thread. Use :func:`ros_graph` as a context manager to tear down.
    """

    def __init__(self):
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor

        self.context = Context()
        rclpy.init(context=self.context, domain_id=DOMAIN_ID)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.nodes = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        while not self._stop.is_set() and self.context.ok():
            try:
                self.executor.spin_once(timeout_sec=0.05)
            except Exception:  # context shut down under us
                if self._stop.is_set() or not self.context.ok():
                    return
                raise

    def node(self, name: str, **kwargs):
        """A new node in this context, added to the executor."""
        import rclpy

        n = rclpy.create_node(name, context=self.context, **kwargs)
        self.nodes.append(n)
        self.executor.add_node(n)
        return n

    def add(self, node):
        """Spin an already built node (made with ``context=graph.context``) in this graph."""
        self.nodes.append(node)
        self.executor.add_node(node)
        return node

    def close(self) -> None:
        """Stop the executor thread, destroy the nodes and shut the context down."""
        import rclpy

        self._stop.set()
        self._thread.join(5)
        self.executor.shutdown(timeout_sec=1)
        for n in self.nodes:
            n.destroy_node()
        if self.context.ok():
            rclpy.shutdown(context=self.context)


@contextlib.contextmanager
def ros_graph():
    """``with ros_graph() as g: node = g.node('x')`` (the graph is torn down at the end)."""
    g = InProcessGraph()
    try:
        yield g
    finally:
        g.close()


def wait_for_subscribers(publisher, count: int, timeout: float) -> None:
    """Wait until ``publisher`` has at least ``count`` matched subscriptions."""
    wait_for(lambda: publisher.get_subscription_count() >= count, timeout,
             what=f"{count} subscriber(s) on {publisher.topic_name}")


def wait_for_publishers(node, topic: str, count: int, timeout: float) -> None:
    """Wait until ``topic`` has at least ``count`` publishers in the graph ``node`` sees."""
    wait_for(lambda: node.count_publishers(topic) >= count, timeout,
             what=f"{count} publisher(s) on {topic}")


#: the tasks of :func:`write_transition_bag` and the slope of each one's dynamics
TRANSITION_TASKS = ("src", "near", "far")
_SLOPE = {"src": 0.1, "near": 0.15, "far": 1.0}


def write_transition_bag(path, total: int, steps: int = 100, seed: int = 0,
                         task_list: bool = True, spacing_ns: int = 1_000_000):
    """A bag of ``total`` transitions (s 3, a 2) over :data:`TRANSITION_TASKS` in turn, as a
    sim publishes them (episodes of ``steps``), ``spacing_ns`` apart, after the sim's task list
    on ``/aedist/sim/tasks`` (latched) when ``task_list``."""
    import numpy as np
    from rclpy.serialization import serialize_message
    from aedist_ros.bag import BagWriter
    from aedist_ros.bag.qos import QosProfile
    from aedist_ros.ros import codec, topics as T

    rng = np.random.default_rng(seed)
    tasks = TRANSITION_TASKS
    state = {t: rng.normal(size=3) for t in tasks}
    with BagWriter(str(path)) as w:
        w.add_topic(T.full_name(T.TRANSITION), T.F64_ARRAY, [QosProfile(reliability="reliable")])
        t_ns = 1_000_000_000
        if task_list:
            w.add_topic(T.full_name(T.SIM_TASKS), T.F64_ARRAY,
                        [QosProfile(reliability="reliable", durability="transient_local")])
            msg = codec.to_msg(*codec.encode_task_list(codec.TaskList(
                list(tasks), [(3, 2)] * len(tasks))))
            w.write(T.full_name(T.SIM_TASKS), serialize_message(msg), t_ns)
        for i in range(total):
            task = tasks[i % len(tasks)]
            ep, k = divmod(i // len(tasks), steps)
            s = state[task]
            a = rng.normal(size=2)
            s2 = 0.9 * s + _SLOPE[task] * np.concatenate([a, a])[:3] + 0.01 * rng.normal(size=3)
            tr = codec.Transition(task, ep, k, 0.05 * k, 0.0, k == steps - 1, s, a, s2, "meta")
            t_ns += spacing_ns
            w.write(T.full_name(T.TRANSITION),
                    serialize_message(codec.to_msg(*codec.encode_transition(tr))), t_ns)
            state[task] = rng.normal(size=3) if k == steps - 1 else s2
    return path
