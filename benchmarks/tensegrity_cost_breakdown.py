"""Where the tensegrity's physics step spends its time: one 1.25 ms MuJoCo substep of the
shipped model against the same model with one part switched off (sensors, air drag, contacts,
all constraints) -- the parts a cheaper step could drop or skip, and the floor left when they
are gone (issue 13, item 3: a control step >= 2x cheaper at the same behaviour).

Each variant: ``--rounds`` rounds of ``--substeps`` ``mj_step`` calls under random rest-length
commands (held 40 substeps, the control period), process CPU time per substep (the machine is
shared), the best round. Only the timing is measured; switching a part off changes what the
robot does (except sensors, which only report). Usage::

    python benchmarks/tensegrity_cost_breakdown.py [--out FILE.json] [--rounds 5]
"""
from __future__ import annotations

import argparse
import time

import mujoco
import numpy as np
from benchlib import add_out_argument, emit, machine

from aedist_ros.sim.tensegrity import DEFAULT_MODEL_PATH, FRAME_SKIP

DSBL = mujoco.mjtDisableBit


def substep_us(model: mujoco.MjModel, substeps: int) -> float:
    """Process CPU microseconds per ``mj_step`` over ``substeps`` steps (seeded commands)."""
    data = mujoco.MjData(model)
    rng = np.random.default_rng(0)
    lo, hi = model.actuator_ctrlrange[:, 0], model.actuator_ctrlrange[:, 1]
    mujoco.mj_forward(model, data)
    t = time.process_time()
    for i in range(substeps):
        if i % FRAME_SKIP == 0:
            data.ctrl[:] = rng.uniform(lo, hi)
        mujoco.mj_step(model, data)
    return (time.process_time() - t) / substeps * 1e6


def variants() -> dict[str, mujoco.MjModel]:
    def load(edit=None):
        m = mujoco.MjModel.from_xml_path(str(DEFAULT_MODEL_PATH))
        if edit:
            edit(m)
        return m

    def off(*bits):
        def edit(m):
            for b in bits:
                m.opt.disableflags |= b
        return edit

    def no_drag(m):
        m.opt.density = 0.0
        m.opt.viscosity = 0.0

    def bare(m):
        off(DSBL.mjDSBL_SENSOR, DSBL.mjDSBL_CONSTRAINT)(m)
        no_drag(m)

    return {"shipped": load(), "no sensors": load(off(DSBL.mjDSBL_SENSOR)),
            "no air drag": load(no_drag), "no contacts": load(off(DSBL.mjDSBL_CONTACT)),
            "no constraints": load(off(DSBL.mjDSBL_CONSTRAINT)),
            "no sensors, drag, constraints": load(bare)}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--rounds", type=int, default=5)
    p.add_argument("--substeps", type=int, default=4000)
    add_out_argument(p)
    a = p.parse_args(argv)
    models = variants()
    best = {name: min(substep_us(m, a.substeps) for _ in range(a.rounds))
            for name, m in models.items()}
    base = best["shipped"]
    emit({"machine": machine(f"MuJoCo {mujoco.__version__}"), "rounds": a.rounds,
          "substeps_per_round": a.substeps, "frame_skip": FRAME_SKIP,
          "timestep_s": float(models["shipped"].opt.timestep),
          "substep_cpu_us": {k: round(v, 3) for k, v in best.items()},
          "share_of_shipped": {k: round(v / base, 3) for k, v in best.items()},
          "control_step_cpu_us_shipped": round(base * FRAME_SKIP, 1)}, a.out, indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
