"""Evidence run: transitions lost between ``replay_bag`` and ``aedist_node`` over real DDS, per
bag size and replay rate (issue 11, item 2).

For each bag size (synthetic transitions of 3 tasks, 1 ms apart in the bag, i.e. 1 000
transitions/s at ``--rate 1``, with the sim's task list) and each rate (``--rate R`` or
``--fast``): a fresh ``aedist_node`` process (its console script, scoring switched off by a
``min_source_samples`` no bag reaches, ``expect_received`` = the bag's transitions), then
``replay_bag`` as its own process, then one ``score_now`` call, whose reply gives the
node's intake counters for exactly the snapshot it took. Lost = transitions in the bag -
received. A lost transition shows as ``received`` short of the bag (the reply then says
``timeout``) and as ``sequence_gaps``.

Writes ``benchmarks/results/replay_loss.json`` (and prints it). Usage::

    python benchmarks/evidence_replay_loss.py [--sizes 1000 20000 100000] [--quick]
"""
from __future__ import annotations

import argparse
import json
import os
import re
import sys
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(os.path.dirname(HERE), "test"))

import graph_utils as G  # noqa: E402  (isolated domain, spawn, env)
from benchlib import add_out_argument, emit, machine  # noqa: E402

#: replay rates per bag size (None = --fast); the slow rates only where a run stays short
RATES = {1000: (1.0, 10.0, 100.0, None), 20000: (10.0, 100.0, None), 100000: (100.0, None)}
OUT = os.path.join(HERE, "results", "replay_loss.json")


def score_now(timeout: float) -> dict:
    """One score_now call; the reply's JSON."""
    from std_srvs.srv import Trigger
    from aedist_ros.ros import topics as T

    with G.ros_graph() as g:
        cli = g.node("asker").create_client(Trigger, T.SRV_SCORE_NOW)
        if not cli.wait_for_service(timeout_sec=60):
            raise RuntimeError("aedist_node's score_now did not appear")
        fut = cli.call_async(Trigger.Request())
        G.wait_for(fut.done, timeout, what="score_now reply")
        return json.loads(fut.result().message)


def one_run(bag: str, n: int, rate, work: str) -> dict:
    """aedist_node + replay_bag at ``rate`` (None: --fast); the node's counts afterwards."""
    ae = G.spawn("aedist_node", "--ros-args", "-p", "score_on_timer:=false",
                 "-p", "min_source_samples:=10000000", "-p", "max_samples_per_task:=200000",
                 "-p", f"expect_received:={n}", "-p", "score_now_timeout_s:=60.0",
                 log_dir=work, name="aedist_node")
    try:
        flags = ["--fast"] if rate is None else ["--rate", str(rate)]
        t0 = time.monotonic()
        rep = G.spawn("replay_bag", bag, *flags, "--wait-subscribers", "1", log_dir=work,
                      name="replay")
        code = rep.wait(1200)
        wall = time.monotonic() - t0
        m = re.search(r"published \d+ messages on \d+ topics in ([0-9.]+) s", rep.stderr())
        reply = score_now(120)
    finally:
        ae.stop()
    return {"transitions": n, "rate": "fast" if rate is None else rate,
            "replay_exit": code, "replay_s": float(m.group(1)) if m else None,
            "replay_wall_s": round(wall, 2),
            "received": reply["received"], "lost": n - reply["received"],
            "dropped": reply["dropped"], "sequence_gaps": reply["sequence_gaps"],
            "unannounced": reply["unannounced"], "reply_status": reply["status"]}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--sizes", type=int, nargs="+", default=sorted(RATES))
    p.add_argument("--quick", action="store_true", help="only --fast (a smoke run)")
    add_out_argument(p, OUT)
    args = p.parse_args(argv)
    runs = []
    host = machine()   # the load before the runs
    t0 = time.monotonic()
    with tempfile.TemporaryDirectory(prefix="replay_loss_") as tmp:
        for n in args.sizes:
            bag = str(G.write_transition_bag(os.path.join(tmp, f"bag_{n}"), n))
            for rate in (None,) if args.quick else RATES.get(n, (10.0, None)):
                run = one_run(bag, n, rate, tmp)
                print(json.dumps(run), file=sys.stderr, flush=True)
                runs.append(run)
    doc = {"benchmark": "evidence_replay_loss", "command": "python benchmarks/"
           "evidence_replay_loss.py" + (" --quick" if args.quick else ""),
           "machine": host, "load_average_end": round(os.getloadavg()[0], 2),
           "seconds": round(time.monotonic() - t0, 1), "runs": runs,
           "total_lost": sum(r["lost"] for r in runs),
           "all_zero_loss": all(r["lost"] == 0 and r["sequence_gaps"] == 0 for r in runs)}
    emit(doc, args.out, indent=2)
    return 0 if doc["all_zero_loss"] else 1


if __name__ == "__main__":
    raise SystemExit(main())
