"""Benchmark: AEDist scoring throughput against a bare forward + MSE, and AE training time.

Scoring: ``AEDist.score`` on N target transitions (validation, standardisation with the source
statistics, batched forward, per-sample and per-dimension errors, exact mean) against the bare
baseline run in the same process: the same model, ``torch.no_grad()`` forward + MSE on the same
already-standardised float32 tensor with the same batch size. Rounds alternate; the best time of
each is used. ``ratio`` = score transitions per CPU-second over bare transitions per CPU-second
(process CPU time, which other users of a shared machine disturb far less than wall time; goal
>= 0.8); ``ratio_wall`` is the same from wall-clock time.

Training: seconds per epoch of ``AEDist.fit`` (default config, 10% of episodes held out for early
stopping, so an epoch is 0.9 N tuples plus a held-out evaluation; best epoch of ``history``)
against a bare Adam loop over the same number of minibatches of the same model;
``train_ratio`` = bare / fit CPU time per epoch (wall times reported too). ``fit_total_s`` is
the whole first ``fit`` (2 epochs plus the one-off set-up: standardiser, split, model build).

Tuple sizes: the 6-bar tensegrity (ds 39, da 24: D = 102) and the Ant (ds 27, da 8: D = 62),
synthetic linear dynamics. One thread (``torch.set_num_threads(1)``).

Usage: ``.venv/bin/python benchmarks/bench_metric.py [--n 100000] [--rounds 5] [--epochs 2]
[--out FILE]``
"""

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import torch  # noqa: E402
from benchlib import add_out_argument, emit, machine  # noqa: E402

from aedist_ros.metric import AEDist  # noqa: E402
from aedist_ros.metric.synthetic import linear_family  # noqa: E402

SHAPES = {"tensegrity": (39, 24), "ant": (27, 8)}


def make_data(ds, da, n, seed):
    """About ``n`` transitions in episodes of 200 steps."""
    episodes = max(2, n // 200)
    return linear_family(0.3, n_episodes=episodes, horizon=200, ds=ds, da=da, seed=seed)


def bare_score(model, x, batch):
    """Baseline: no_grad forward + MSE per batch on a ready float32 tensor."""
    total = 0.0
    with torch.no_grad():
        for i in range(0, x.shape[0], batch):
            xb = x[i:i + batch]
            total += float(torch.mean((model(xb) - xb) ** 2)) * xb.shape[0]
    return total / x.shape[0]


def timed(fn):
    """``(result, wall seconds, process CPU seconds)`` of ``fn()``."""
    w0, c0 = time.perf_counter(), time.process_time()
    out = fn()
    return out, time.perf_counter() - w0, time.process_time() - c0


def bench_score(metric, target, rounds):
    """Best wall and CPU seconds of ``metric.score`` and of the bare loop, alternating."""
    x = torch.from_numpy(metric.standardizer.transform(target.tuples()))
    batch = metric.config.score_batch_size
    metric.model.eval()
    rec = {"score": [], "bare": []}
    value = bare = None
    for _ in range(rounds):
        res, w, c = timed(lambda: metric.score(target))
        value = res.value
        rec["score"].append((w, c))
        bare, w, c = timed(lambda: bare_score(metric.model, x, batch))
        rec["bare"].append((w, c))
    best = {k: (min(t[0] for t in v), min(t[1] for t in v)) for k, v in rec.items()}
    return best, value, bare


def bare_train_epoch(model, x, batch, steps, gen):
    """Baseline: plain Adam + MSE over ``steps`` shuffled minibatches."""
    opt = torch.optim.Adam(model.parameters(), lr=1e-3)
    perm = torch.randperm(x.shape[0], generator=gen)
    w0, c0 = time.perf_counter(), time.process_time()
    for k in range(steps):
        xb = x[perm[k * batch:(k + 1) * batch]]
        loss = torch.mean((model(xb) - xb) ** 2)
        opt.zero_grad()
        loss.backward()
        opt.step()
    return time.perf_counter() - w0, time.process_time() - c0


def main(argv=None):
    """Run the benchmark and print one JSON object."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--n", type=int, default=100_000, help="transitions per data set")
    ap.add_argument("--rounds", type=int, default=10, help="scoring rounds per variant")
    ap.add_argument("--epochs", type=int, default=2, help="training epochs timed")
    add_out_argument(ap)
    args = ap.parse_args(argv)
    torch.set_num_threads(1)
    out = {"benchmark": "metric", "n": args.n, "threads": 1,
           "machine": machine(),
           "torch": torch.__version__, "results": {}}
    for name, (ds, da) in SHAPES.items():
        src = make_data(ds, da, args.n, seed=1)
        tgt = make_data(ds, da, args.n, seed=2)
        metric = AEDist(epochs=args.epochs, patience=0)
        t0 = time.perf_counter()
        metric.fit(src)
        fit_s = time.perf_counter() - t0
        per_epoch = min(h["seconds"] for h in metric.history)
        per_epoch_cpu = min(h["cpu_seconds"] for h in metric.history)
        n_train = len(metric.train_rows_)
        steps = -(-n_train // metric.config.batch_size)
        x_train = torch.from_numpy(metric.standardizer.transform(src.tuples()[metric.train_rows_]))
        gen = torch.Generator().manual_seed(0)
        bare = [bare_train_epoch(metric.model, x_train, metric.config.batch_size, steps, gen)
                for _ in range(args.epochs)]
        bare_epoch = min(b[0] for b in bare)
        bare_epoch_cpu = min(b[1] for b in bare)
        best, value, bare = bench_score(metric, tgt, args.rounds)
        (ts, ts_cpu), (tb, tb_cpu) = best["score"], best["bare"]
        out["results"][name] = {
            "tuple_dim": metric.input_dim, "latent": metric.arch["latent"],
            "hidden": list(metric.config.hidden), "score_batch_size":
                metric.config.score_batch_size, "n_target": len(tgt),
            "score_transitions_per_s": round(len(tgt) / ts),
            "bare_transitions_per_s": round(len(tgt) / tb),
            "ratio_wall": round(tb / ts, 3),
            "score_transitions_per_cpu_s": round(len(tgt) / ts_cpu),
            "bare_transitions_per_cpu_s": round(len(tgt) / tb_cpu),
            "ratio": round(tb_cpu / ts_cpu, 3),
            "score_value": value, "bare_value": bare,
            "train_tuples_per_epoch": n_train,
            "train_s_per_epoch": round(per_epoch, 3),
            "bare_train_s_per_epoch": round(bare_epoch, 3),
            "train_cpu_s_per_epoch": round(per_epoch_cpu, 3),
            "bare_train_cpu_s_per_epoch": round(bare_epoch_cpu, 3),
            "train_ratio": round(bare_epoch_cpu / per_epoch_cpu, 3),
            "fit_total_s": round(fit_s, 3),
        }
    out["ratio_min"] = min(r["ratio"] for r in out["results"].values())
    out["goal_ratio"] = 0.8
    emit(out, args.out)


if __name__ == "__main__":
    main()
