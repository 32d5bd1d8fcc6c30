"""Adaptation protocol on the ant_direction runs and a summary in results/maml_ant_direction/.

Run after (or while) scripts/ant_direction_evidence.sh trains: it evaluates each seed's best
checkpoint so far (0 and 1 VPG steps on 20 held-out tasks, 20 trajectories each, plus a
random-init row), copies the learning curves and writes README.md with the budgets.
"""
import json
import os
import platform
import shutil
import subprocess
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
OUT = os.path.join(ROOT, "results", "maml_ant_direction")
BIN = os.path.dirname(sys.executable)


def main() -> int:
    os.makedirs(OUT, exist_ok=True)
    rows = []
    for seed in (0, 1):
        run = os.path.join(ROOT, "runs", f"ant_direction_s{seed}")
        ckpt = os.path.join(run, "checkpoints", "best.safetensors")
        if not os.path.exists(ckpt):
            print(f"no checkpoint yet for seed {seed}: {ckpt}", file=sys.stderr)
            continue
        dest = os.path.join(OUT, f"seed{seed}")
        os.makedirs(dest, exist_ok=True)
        for name in ("curve.csv", "curve.json", "curve.png", "eval.csv"):
            if os.path.exists(os.path.join(run, name)):
                shutil.copy(os.path.join(run, name), dest)
        t0 = time.time()
        cmd = [os.path.join(BIN, "adapt_maml"), "--checkpoint", ckpt, "--random", "--tasks",
               "20", "--steps", "1", "--trajs", "20", "--seed", "0", "--out",
               os.path.join(dest, "adapt"), "--quiet"]
        subprocess.run(cmd, check=True)
        with open(os.path.join(dest, "adapt", "adapt.json")) as f:
            adapt = json.load(f)
        with open(os.path.join(run, "curve.json")) as f:
            curve = json.load(f)
        last = curve[-1]
        rows.append({"seed": seed, "iterations": last["iteration"] + 1,
                     "env_steps": last["env_steps"], "train_wall_s": last["wall_time"],
                     "adapt_wall_s": time.time() - t0, "adapt": adapt,
                     "command": " ".join(os.path.relpath(c, ROOT) if c.startswith(ROOT) else c
                                         for c in cmd)})
    with open(os.path.join(OUT, "summary.json"), "w") as f:
        json.dump({"machine": f"{platform.machine()}, {os.cpu_count()} cores, no GPU",
                   "runs": rows}, f, indent=1, default=str)
    _write_readme(rows)
    print(json.dumps([{k: r[k] for k in ("seed", "iterations", "env_steps")} for r in rows]))
    return 0


def _write_readme(rows) -> None:
    lines = ["# MAML-TRPO on Ant forward/backward (issue evidence)", "",
             "Commands: `bash scripts/ant_direction_evidence.sh [ITERATIONS]` trains or resumes "
             "both seeds (preset `ant_direction`: meta-batch 40, 40 trajectories per task, "
             "horizon 200, second order), then `scripts/ant_direction_report.py` runs the "
             "adaptation protocol on each seed's best checkpoint: 20 held-out test tasks "
             "(10 forward, 10 backward), 20 trajectories per task and step, 0 and 1 VPG steps "
             "(alpha 0.1), plus a random-initialisation row.", "",
             f"Machine: {platform.machine()}, {os.cpu_count()} CPU cores, no GPU (both seeds "
             "trained at the same time, one torch thread each).", "",
             "| seed | meta-iterations | env steps | train wall s | MAML 0 steps | MAML 1 step "
             "| random init 0 | random init 1 |", "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        m = r["adapt"]["methods"]
        cell = [f"{a:.2f} +- {b:.2f}" for a, b in zip(m["maml"]["mean"], m["maml"]["std"])]
        rnd = [f"{a:.2f} +- {b:.2f}" for a, b in zip(m["random"]["mean"], m["random"]["std"])]
        lines.append(f"| {r['seed']} | {r['iterations']} | {r['env_steps']} | "
                     f"{float(r['train_wall_s']):.0f} | {cell[0]} | {cell[1]} | {rnd[0]} | "
                     f"{rnd[1]} |")
    lines += ["", "Cells: mean return over the 20 test tasks +- std over tasks. Reference "
              "(cbfinn/maml_rl, 40 test tasks, horizon 200): MAML 8.7 before and 499.2 after "
              "one step, oracle 524.8, after up to 500-800 meta-iterations.", "",
              "Per-seed details: `seed*/adapt/adapt.md`, learning curves `seed*/curve.csv` "
              "and `seed*/curve.png`."]
    with open(os.path.join(OUT, "README.md"), "w") as f:
        f.write("\n".join(lines) + "\n")


if __name__ == "__main__":
    raise SystemExit(main())
