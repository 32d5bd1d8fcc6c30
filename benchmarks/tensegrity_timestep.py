"""The tensegrity's timestep and integrator: stability at every incline, cost, gait speeds.

For each candidate (integrator, timestep) the shipped MJCF is copied with only its
``<option timestep=... integrator=...>`` changed, and the environment steps it
``CONTROL_DT / timestep`` times per 50 ms control step. Three measurements per candidate:

1. **Stability** (the check of ``test/test_tensegrity_model.py``, here at every incline of the
   family's sweep, -30..30 step 10, and ``--seeds`` action seeds each): 60 s of random
   rest-length commands (zero-order hold per control step), every substep recorded by
   ``mujoco.rollout``; stable = finite state, no MuJoCo warning, no end cap more than 2 cm
   into the ground. The worst sink is reported.
2. **Cost**: process CPU microseconds per control step of ``TensegrityEnv.step`` (random
   actions, median of rounds; CPU time because the machine is shared).
3. **Gait**: ``tensegrity_demo``'s scripted gait speed (20 s, seed 0) at 0, 10 and 20 degrees,
   and its relative change against the shipped model.

Usage: ``python benchmarks/tensegrity_timestep.py [--out FILE.json] [--seeds 2] [--quick]``;
prints the JSON object (also written to ``--out``).
"""
from __future__ import annotations

import argparse
import json
import os
import re
import statistics
import tempfile
import time

import mujoco
import numpy as np
from benchlib import add_out_argument, emit, machine
from mujoco import rollout

from aedist_ros.sim.gait import gait_speed
from aedist_ros.sim.tensegrity import (DEFAULT_MODEL_PATH, FRAME_SKIP, TensegrityEnv,
                                       make_task)

#: control period (s) every candidate keeps
CONTROL_DT = 0.05
#: candidates: integrator -> timesteps (s), each dividing CONTROL_DT
CANDIDATES = {"Euler": (0.00125, 0.0015625, 0.002, 0.0025),
              "implicitfast": (0.00125, 0.002, 0.0025, 0.003125, 0.005),
              "RK4": (0.0025, 0.003125, 0.005, 0.00625)}
#: the same with MuJoCo's ``refsafe`` flag disabled: the contacts keep their 2.5 ms time
#: constant instead of having it clamped to 2 x timestep (stiffer contacts at a longer step,
#: at the risk of the integrator's stability; the check decides)
NO_REFSAFE = {"Euler": (0.002, 0.0025), "implicitfast": (0.0025,)}
INCLINES = (-30.0, -20.0, -10.0, 0.0, 10.0, 20.0, 30.0)
SINK_TOLERANCE = 0.02
GAIT_INCLINES = (0.0, 10.0, 20.0)


def variant_xml(integrator: str, timestep: float, directory: str, refsafe: bool = True) -> str:
    """A copy of the shipped MJCF with another integrator and timestep (and, with
    ``refsafe=False``, ``<flag refsafe="disable"/>``); returns its path."""
    with open(DEFAULT_MODEL_PATH) as fh:
        xml = fh.read()
    new, count = re.subn(r'<option timestep="[^"]*" integrator="[^"]*"',
                         f'<option timestep="{timestep!r}" integrator="{integrator}"', xml)
    if count != 1:
        raise RuntimeError("the MJCF's <option> line was not found")
    if not refsafe:
        new, count = re.subn(r'(<option timestep="[^"]*"[^>]*?)\s*/>',
                             r'\1><flag refsafe="disable"/></option>', new)
        if count != 1:
            raise RuntimeError("the MJCF's <option> element is not self-closing")
    tag = "" if refsafe else "_norefsafe"
    path = os.path.join(directory, f"tensegrity_{integrator}_{timestep:.7f}{tag}.xml")
    with open(path, "w") as fh:
        fh.write(new)
    return path


def stability(model_path: str, frame_skip: int, incline: float, seed: int,
              seconds: float = 60.0) -> dict:
    """60 s of random commands; returns finiteness, warnings and the worst end-cap sink."""
    env = TensegrityEnv(task=make_task(incline), seed=1, horizon=10 ** 9,
                        model_path=model_path, frame_skip=frame_skip)
    try:
        env.reset(seed=1)
        m, d = env.physics.model, env.physics.data
        z_idx = env.layout.pos_idx.reshape(12, 3)[:, 2]
        lo, hi = m.actuator_ctrlrange.T
        rng = np.random.default_rng(seed)
        n_ctrl = int(round(seconds / env.dt))
        ctrl = np.repeat(rng.uniform(lo, hi, size=(n_ctrl, m.nu)), frame_skip, axis=0)
        spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
        state0 = np.empty(mujoco.mj_stateSize(m, spec))
        mujoco.mj_getState(m, d, state0, spec)
        states, sensors = rollout.rollout(m, d, state0, ctrl[None])
        zs = sensors[0][:, z_idx]
        finite = bool(np.isfinite(states).all() and np.isfinite(zs).all())
        warnings = int(sum(d.warning[i].number for i in range(len(d.warning))))
        sink = float(env.layout.cap_radius - np.nanmin(zs)) if finite else float("inf")
        return {"incline": incline, "seed": seed, "finite": finite, "warnings": warnings,
                "sink_m": round(sink, 5),
                "stable": finite and warnings == 0 and sink < SINK_TOLERANCE}
    finally:
        env.close()


def step_cost_us(model_path: str, frame_skip: int, rounds: int = 3, steps: int = 100) -> float:
    """Median process-CPU microseconds per control step of TensegrityEnv.step."""
    env = TensegrityEnv(task=make_task(10.0), seed=0, horizon=10 ** 9, model_path=model_path,
                        frame_skip=frame_skip)
    actions = np.random.default_rng(0).uniform(-1, 1, size=(steps, 24))
    out = []
    try:
        for _ in range(rounds):
            env.reset(seed=0)
            c0 = time.process_time()
            for a in actions:
                env.step(a)
            out.append((time.process_time() - c0) / steps * 1e6)
    finally:
        env.close()
    return round(statistics.median(out), 1)


def main(argv=None) -> dict:
    """Run the study and print (and write) one JSON object."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_out_argument(ap)
    ap.add_argument("--seeds", type=int, default=2, help="action seeds per incline")
    ap.add_argument("--quick", action="store_true", help="10 s instead of 60 s (not evidence)")
    args = ap.parse_args(argv)
    seconds = 10.0 if args.quick else 60.0
    out: dict = {"machine": machine(),   # the load at the start
                 "shipped_frame_skip": FRAME_SKIP, "control_dt_s": CONTROL_DT,
                 "seconds": seconds, "inclines": list(INCLINES), "seeds": args.seeds,
                 "sink_tolerance_m": SINK_TOLERANCE, "candidates": []}
    t_start = time.time()
    with tempfile.TemporaryDirectory() as tmp:
        baseline = None
        grid = [(i, dt, True) for i, steps in CANDIDATES.items() for dt in steps] + \
            [(i, dt, False) for i, steps in NO_REFSAFE.items() for dt in steps]
        for integrator, dt, refsafe in grid:
            fs = int(round(CONTROL_DT / dt))
            path = variant_xml(integrator, dt, tmp, refsafe)
            runs = [stability(path, fs, inc, 100 + int(inc) + 1000 * k, seconds)
                    for inc in INCLINES for k in range(args.seeds)]
            row = {"integrator": integrator, "timestep_s": dt, "substeps": fs,
                   "refsafe": refsafe,
                   "stable": all(r["stable"] for r in runs),
                   "worst_sink_m": max(r["sink_m"] for r in runs),
                   "unstable_runs": [r for r in runs if not r["stable"]],
                   "step_cpu_us": step_cost_us(path, fs)}
            if row["stable"]:
                row["gait"] = [gait_speed(inc, 20.0, 0, env_kwargs={
                    "model_path": path, "frame_skip": fs})["speed_mps"]
                    for inc in GAIT_INCLINES]
            if integrator == "Euler" and dt == 0.00125 and refsafe:
                baseline = row
            out["candidates"].append(row)
            print(json.dumps(row), flush=True)
    for row in out["candidates"]:
        row["cost_vs_shipped"] = round(row["step_cpu_us"] / baseline["step_cpu_us"], 3)
        if "gait" in row:
            row["gait_rel_change"] = [round((g - b) / abs(b), 4)
                                      for g, b in zip(row["gait"], baseline["gait"])]
    out["largest_stable_timestep_s"] = {
        integ: max([r["timestep_s"] for r in out["candidates"]
                    if r["integrator"] == integ and r["stable"] and r["refsafe"]],
                   default=None)
        for integ in CANDIDATES}
    out["largest_stable_timestep_no_refsafe_s"] = {
        integ: max([r["timestep_s"] for r in out["candidates"]
                    if r["integrator"] == integ and r["stable"] and not r["refsafe"]],
                   default=None)
        for integ in NO_REFSAFE}
    out["wall_s"] = round(time.time() - t_start, 1)
    out["load_average_end"] = round(os.getloadavg()[0], 2)
    return emit(out, args.out, indent=1)


if __name__ == "__main__":
    main()
