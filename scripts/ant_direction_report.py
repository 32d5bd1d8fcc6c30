"""Adaptation protocol on the ant_direction runs and a summary in results/maml_ant_direction/.

Run after (or while) scripts/ant_direction_evidence.sh trains: it evaluates each seed's best
checkpoint so far (0 and 1 VPG steps on 20 held-out tasks, 40 trajectories each as in training,
plus a random-init row), copies the learning curves and writes README.md with the budgets.
Usage: scripts/ant_direction_report.py [--preset ant_direction_mb10]
"""
import argparse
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
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--preset", default="ant_direction_mb10",
                    help="MAML preset the runs were trained with (runs/<preset>_s<seed>)")
    ap.add_argument("--trajs", type=int, default=40, help="trajectories per task and step")
    ap.add_argument("--experts", default=os.path.join(ROOT, "runs", "experts"),
                    help="expert cache for the oracle row (train_experts --family "
                         "ant_direction --cache DIR); skipped when it holds none")
    ap.add_argument("--readme-only", action="store_true",
                    help="rewrite README.md from summary.json (no evaluation)")
    args = ap.parse_args()
    if args.readme_only:
        with open(os.path.join(OUT, "summary.json")) as f:
            _write_readme(json.load(f)["runs"])
        return 0
    os.makedirs(OUT, exist_ok=True)
    rows = []
    for seed in (0, 1):
        run = os.path.join(ROOT, "runs", f"{args.preset}_s{seed}")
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
        # paths relative to the repository (run from there): the JSON records them
        cmd = [os.path.join(BIN, "adapt_maml"), "--checkpoint", os.path.relpath(ckpt, ROOT),
               "--random", "--tasks", "20", "--steps", "1", "--trajs", str(args.trajs),
               "--seed", "0", "--out", os.path.relpath(os.path.join(dest, "adapt"), ROOT),
               "--quiet"]
        if args.experts and os.path.isdir(os.path.join(args.experts, "ant_direction")):
            # the oracle row (cached experts)
            cmd[-1:-1] = ["--experts", os.path.relpath(args.experts, ROOT)]
        subprocess.run(cmd, check=True, cwd=ROOT)
        with open(os.path.join(dest, "adapt", "adapt.json")) as f:
            adapt = json.load(f)
        with open(os.path.join(run, "curve.json")) as f:
            curve = json.load(f)
        last = curve[-1]
        best = max(curve, key=lambda r: r["post_return"])
        rows.append({"seed": seed, "preset": args.preset, "trajs": args.trajs,
                     "train_first": [curve[0]["pre_return"], curve[0]["post_return"]],
                     "train_last": [last["pre_return"], last["post_return"]],
                     "train_best": [best["iteration"], best["pre_return"], best["post_return"]],
                     "iterations": last["iteration"] + 1,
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
    preset = rows[0]["preset"] if rows else "ant_direction_mb10"
    trajs = rows[0]["trajs"] if rows else 40
    lines = ["# MAML-TRPO on Ant forward/backward (issue evidence)", "",
             "Commands: `bash scripts/ant_direction_evidence.sh [ITERATIONS] [PRESET]` trains "
             f"or resumes both seeds (preset `{preset}`: the reference settings of "
             "cbfinn/maml_rl -- 40 trajectories per task, horizon 200, alpha 0.1, second-order "
             "MAML-TRPO, max KL 0.01, actions as torques in N m (`action_scale` 150) and a "
             "0.02 s control step -- with a 10-task meta-batch), then "
             f"`scripts/ant_direction_report.py --preset {preset}` runs the adaptation "
             "protocol on each seed's best checkpoint: 20 held-out test tasks (10 forward, 10 "
             f"backward), {trajs} trajectories per task and step, 0 and 1 VPG steps (alpha "
             "0.1), plus a random-initialisation row.", "",
             f"Machine: {platform.machine()}, {os.cpu_count()} CPU cores, no GPU (both seeds "
             "trained at the same time, one torch thread each).", "",
             "| seed | meta-iterations | env steps | train wall s | MAML 0 steps | MAML 1 step "
             "| random init 0 | random init 1 | oracle |", "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        m = r["adapt"]["methods"]
        cell = [f"{a:.2f} +- {b:.2f}" for a, b in zip(m["maml"]["mean"], m["maml"]["std"])]
        rnd = [f"{a:.2f} +- {b:.2f}" for a, b in zip(m["random"]["mean"], m["random"]["std"])]
        orc = m.get("oracle")
        orc = f"{orc['mean'][0]:.2f} +- {orc['std'][0]:.2f}" if orc else "n/a"
        lines.append(f"| {r['seed']} | {r['iterations']} | {r['env_steps']} | "
                     f"{float(r['train_wall_s']):.0f} | {cell[0]} | {cell[1]} | {rnd[0]} | "
                     f"{rnd[1]} | {orc} |")
    lines += ["", "Training curve (`curve.csv`, returns of the sampled meta-batch, before / "
              "after the inner step):", "",
              "| seed | iteration 0 | last iteration | best post-adaptation (iteration) |",
              "|---|---|---|---|"]
    for r in rows:
        f0, fl, b = r["train_first"], r["train_last"], r["train_best"]
        lines.append(f"| {r['seed']} | {f0[0]:.1f} / {f0[1]:.1f} | {fl[0]:.1f} / {fl[1]:.1f} "
                     f"| {b[1]:.1f} / {b[2]:.1f} ({b[0]}) |")
    lines += ["", "Where this stands against the reference (8.7 -> 499.2, a one-step gain of "
              "490.5, oracle 524.8):", ""]
    for r in rows:
        m = r["adapt"]["methods"]
        pre, post = m["maml"]["mean"][0], m["maml"]["mean"][1]
        rnd = m["random"]["mean"][1] - m["random"]["mean"][0]
        orc = m.get("oracle")
        tail = (f"; {100 * post / orc['mean'][0]:.0f} % of this project's oracle"
                if orc else "")
        lines.append(f"* seed {r['seed']}: one step gains {post - pre:+.1f} ({pre:.1f} -> "
                     f"{post:.1f}; the random initialisation gains {rnd:+.1f}), "
                     f"{100 * (post - pre) / 490.5:.0f} % of the reference's gain after "
                     f"{r['iterations']} of its 500-800 meta-iterations{tail}.")
    lines += ["", "The gain from one adaptation step is reproduced in kind: the pre-update "
              "return stays at the standing ant's ~9 (the reference's 8.7) while one VPG step "
              "on 40 trajectories turns the meta-policy into a forward or backward walker. It "
              "is not reproduced in size: the learning curves (`seed*/curve.png`) rise fast "
              "for ~100 iterations and then flatten at 40-60 after the step, an order of "
              "magnitude below 499. The budget differs too: the 10-task meta-batch samples a "
              "quarter of the reference's data per iteration, and ~270 iterations are about "
              "half of its 500-800; whether more iterations or the full meta-batch close the "
              "gap is open. The "
              "oracle row is single-task TRPO per direction (`params/experts/ant_direction.yaml`"
              ": 500 iterations x 100 trajectories, 10 M steps each), far weaker than the "
              "reference's oracle (524.8), which had the task in its observation and MAML's "
              "batch sizes; the random-init row uses one fixed seed, so it is the same for "
              "both meta-policy seeds."]
    lines += ["", "Cells: mean return over the 20 test tasks +- std over tasks. Reference "
              "(cbfinn/maml_rl, 40 test tasks, horizon 200): MAML 8.7 before and 499.2 after "
              "one step, oracle 524.8, after up to 500-800 meta-iterations.", "",
              "Per-seed details: `seed*/adapt/adapt.md`, learning curves `seed*/curve.csv` "
              "and `seed*/curve.png`.", "",
              "History: the first runs (session 1; `ant_direction` preset with meta-batch 40) "
              "used normalised actions (`action_scale` 1, the Gymnasium convention) and a "
              "0.05 s control step. With the policy's initial std of 1.0 that explores with "
              "+-150 N m torques, and after 101 / 179 meta-iterations (16.9 M / 19.4 M env "
              "steps) neither seed showed any gain from adaptation (-1.47 -> -0.57 and "
              "0.25 -> -0.83 on 20 held-out tasks). The reference's actions are torques in "
              "N m (rllab's ant.xml: gear 1, ctrlrange +-150), so its std of 1.0 means "
              "+-1 N m. `scripts/ant_action_scale_check.py` (output in "
              "`action_scale_check.json`) shows the difference on ant_direction forward: a "
              "unit-std random policy's episodes last 46.7 steps (return -6.4; the ant jumps "
              "over the 1.0 m healthy limit) with normalised actions and the full 200 (return "
              "8.8, the reference's 8.7 pre-update) with torques; 60 iterations of "
              "single-task TRPO (20 trajectories each) move the return from -2.7 to -1.1 "
              "(first / last tenth of the curve) with normalised actions and from 12.6 to "
              "23.4 with torques."]
    with open(os.path.join(OUT, "README.md"), "w") as f:
        f.write("\n".join(lines) + "\n")


if __name__ == "__main__":
    raise SystemExit(main())
