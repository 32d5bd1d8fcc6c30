"""main_job: the project's main job end to end (README command 1).

1. train a small tensegrity incline meta-policy with the project's MAML trainer
   (``params/maml/main_job.yaml``; skipped when the run directory already has it);
2. ``bringup`` the tensegrity incline graph (``params/graph_tensegrity.yaml``: four inclines,
   lockstep, online adaptation) until every task ran its episodes, recording a bag, and print
   the per-task AEDist table;
3. ``score_bag`` on that bag: per-task table and source x target matrix (JSON, Markdown, PNG).
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import time


def _exe(name: str) -> str:
    here = os.path.join(os.path.dirname(sys.executable), name)
    return here if os.path.exists(here) else name


def _run(cmd: list[str]) -> None:
    print("+ " + " ".join(cmd), flush=True)
    subprocess.run(cmd, check=True)


def main(argv=None) -> int:
    """Console script ``main_job``."""
    p = argparse.ArgumentParser(prog="main_job", description=__doc__.split("\n\n")[0])
    p.add_argument("--out", default="runs/main_job", help="output directory")
    p.add_argument("--params", default="graph_tensegrity", help="graph params file")
    p.add_argument("--preset", default="main_job", help="MAML preset of the meta-policy")
    p.add_argument("--retrain", action="store_true", help="train the meta-policy again")
    p.add_argument("--summary", default=None,
                   help="also write the run's summary JSON here (the README's figures come "
                        "from results/main_job.json, written by scripts/main_job_evidence.sh)")
    args = p.parse_args(argv)
    from aedist_ros.outputs import output_dir_error
    if output_dir_error(args.out):
        p.error(output_dir_error(args.out))
    t0 = time.monotonic()
    load_before = os.getloadavg()
    trained = False
    run_dir = os.path.join(args.out, "policy")
    ckpt = os.path.join(run_dir, "checkpoints", "last.safetensors")
    try:
        if args.retrain and os.path.isdir(run_dir):
            shutil.rmtree(run_dir)
        if not os.path.exists(ckpt):
            _run([_exe("train_maml"), "--preset", args.preset, "--out", run_dir,
                  "--no-progress"])
            trained = True
        t_train = time.monotonic() - t0
        bag = os.path.join(args.out, time.strftime("bag_%Y_%m_%d-%H_%M_%S"))
        _run([_exe("bringup"), "--params", args.params, "--checkpoint", ckpt, "--bag", bag,
              "--until-finished", "--timeout", "240",
              "--scores-json", os.path.join(args.out, "live_scores.json"), "--force"])
        t_graph = time.monotonic() - t0 - t_train
        _run([_exe("score_bag"), bag, "--params", args.params,
              "--out", os.path.join(args.out, "offline_scores"), "--force"])
    except subprocess.CalledProcessError as exc:
        print(f"main_job: step failed with exit code {exc.returncode}: {' '.join(exc.cmd)}",
              file=sys.stderr)
        return exc.returncode or 1
    total = time.monotonic() - t0
    print(f"\nmain_job: done in {total:.1f} s (training {t_train:.1f} s, graph "
          f"{t_graph:.1f} s, offline scoring {total - t_train - t_graph:.1f} s); outputs "
          f"in {args.out}")
    summary = _summary(args, trained, load_before, total, t_train, t_graph)
    for path in filter(None, (os.path.join(args.out, "summary.json"), args.summary)):
        with open(path, "w", encoding="utf-8") as f:
            json.dump(summary, f, indent=2)
            f.write("\n")
    return 0


def _summary(args, trained, load_before, total, t_train, t_graph) -> dict:
    """Timings, load and both score tables of one run (the README quotes this)."""
    def rows(table):
        return [{k: r.get(k) for k in ("task", "distance", "n_samples", "status")}
                for r in table["scores"]]

    with open(os.path.join(args.out, "live_scores.json"), encoding="utf-8") as f:
        live = json.load(f)
    with open(os.path.join(args.out, "offline_scores", "scores.json"), encoding="utf-8") as f:
        offline = json.load(f)["table"]
    return {"command": f"main_job --out {args.out}" + (" --retrain" if args.retrain else ""),
            "params": args.params, "preset": args.preset, "trained_this_run": trained,
            "seconds": {"total": round(total, 1), "training": round(t_train, 1),
                        "graph": round(t_graph, 1),
                        "offline_scoring": round(total - t_train - t_graph, 1)},
            "load_avg_1min": {"before": round(load_before[0], 2),
                              "after": round(os.getloadavg()[0], 2)},
            "cpus": os.cpu_count(), "source": live.get("source"),
            "live": rows(live), "offline": rows(offline),
            "live_equals_offline": rows(live) == rows(offline)}


if __name__ == "__main__":
    raise SystemExit(main())
