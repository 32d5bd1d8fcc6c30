"""report.json and REPORT.md: the machine, writing the report, and its markdown (every number
beside the seed's).
"""
from __future__ import annotations

import json
import os
import platform
import time
from collections import OrderedDict
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

from aedist_ros.experiments.markdown import fmt
from aedist_ros.experiments.reproduce.presets import PARTS, _jsonable
from aedist_ros.experiments.reproduce.runstate import with_used

#: the seed paper's numbers (Tables 1-4): rows are the lower- and the higher-AEDist task
SEED_TABLES = {
    "table1": {"rows": [{"aedist": 1.135, "jumpstart": 14.72, "asymptotic": 82.86,
                         "total_reward": 11067.9},
                        {"aedist": 1.442, "jumpstart": -6.76, "asymptotic": 93.87,
                         "total_reward": 10655.0}]},
    "table2": {"jumpstart_delta": 345.96, "asymptotic_delta": 213.86,
               "total_reward_delta": 106107.0, "transfer_ratio": 5.03},
    "table3": {"rows": [{"aedist": 1.135, "jumpstart": 72.58, "asymptotic": 197.33,
                         "total_reward": 88522.4},
                        {"aedist": 1.442, "jumpstart": -232.27, "asymptotic": -16.53,
                         "total_reward": -17584.2}]},
    "table4": {"jumpstart_delta": 22.86, "asymptotic_delta": -11.00,
               "total_reward_delta": 412.93, "transfer_ratio": 1.04},
}


def _machine() -> dict:
    try:
        import torch
        tv = torch.__version__
    except Exception:  # noqa: BLE001
        tv = None
    try:
        import mujoco
        mv = mujoco.__version__
    except Exception:  # noqa: BLE001
        mv = None
    try:
        load = [round(x, 2) for x in os.getloadavg()]
    except OSError:
        load = None
    return {"machine": platform.machine(), "processor": platform.processor(),
            "cpus": os.cpu_count(), "python": platform.python_version(),
            "system": platform.system(), "torch": tv, "mujoco": mv,
            "load_average_at_start": load, "gpu": False}


@dataclass
class Ledger:
    """The run-wide entries of a report (budget, bags, notes, experts), gathered from the
    parts' jobs in PARTS order and from the parts kept from an earlier run."""

    out: Path
    work: str
    """The work directory as the report names it (relative to ``out`` when inside it)."""
    env_steps: dict = field(default_factory=OrderedDict)
    wall: dict = field(default_factory=OrderedDict)
    bags: list = field(default_factory=list)
    notes: list = field(default_factory=list)
    meta_policies: dict = field(default_factory=dict)
    reused_meta_policies: dict = field(default_factory=dict)
    experts: dict = field(default_factory=OrderedDict)
    """family -> its report entry without the experts used (config, cache, proxy)."""
    used: dict = field(default_factory=OrderedDict)
    """family -> {expert task name: {trained_here, training_env_steps, cache}}."""

    def keep(self, part: str, prev: Mapping[str, Any]) -> None:
        """Take the budget and bags of ``part`` from the earlier report ``prev``."""
        pb = prev.get("budget") or {}
        self.env_steps[part] = int((pb.get("env_steps") or {}).get(part, 0))
        self.wall[part] = float((pb.get("wall_s") or {}).get(part, 0.0))
        self.bags += [b for b in prev.get("bags", [])
                      if str(b.get("section", "")).split("/")[0] == part]

    def keep_run(self, prev: Mapping[str, Any]) -> None:
        """Take the notes, meta-policies and experts the earlier report ``prev`` lists."""
        self.notes += list(prev.get("notes", []))
        self.reused_meta_policies = dict((prev.get("budget") or {}).get("meta_policies") or {})
        for fam, e in (prev.get("experts") or {}).items():
            self.experts.setdefault(fam, {k: v for k, v in (e or {}).items() if k not in (
                "used", "n_used", "n_trained_here", "training_env_steps_used")})
            self.used.setdefault(fam, OrderedDict()).update((e or {}).get("used") or {})

    def add(self, result: Mapping[str, Any]) -> None:
        """Add one part job's result (:func:`~.jobs.part_job`)."""
        for sec, n in result["env_steps"].items():
            self.env_steps[sec] = self.env_steps.get(sec, 0) + int(n)
        self.wall[result["part"]] = float(result["wall_s"])
        self.bags += list(result["bags"])
        self.notes += list(result["notes"])
        self.meta_policies.update(result["meta_policies"])
        for fam, info in result["experts"].items():
            self.experts[fam] = {k: v for k, v in info.items() if k not in (
                "used", "n_used", "n_trained_here", "training_env_steps_used")}
            used = self.used.setdefault(fam, OrderedDict())
            for name, entry in info["used"].items():
                used.setdefault(name, entry)

    def expert_report(self) -> dict:
        """The report's ``experts``: per family its entry with every expert used."""
        return {fam: with_used(info, self.used.get(fam, {}))
                for fam, info in self.experts.items()}


def _write_report(ledger: Ledger, report: dict, t_all: float, final: bool) -> dict:
    """Fill the budget, bags and experts of ``report`` and write report.json and REPORT.md
    (after every part, so an interrupted run keeps what it finished)."""
    report["complete"] = bool(final)
    report["budget"] = {"env_steps": dict(ledger.env_steps),
                        "env_steps_total": int(sum(ledger.env_steps.values())),
                        "wall_s": dict(ledger.wall),
                        "wall_s_total": round(time.perf_counter() - t_all + sum(
                            ledger.wall.get(p, 0.0) for p in report.get("resumed_parts", [])),
                            2),
                        "meta_policies": {**ledger.reused_meta_policies,
                                          **ledger.meta_policies},
                        "notes": ["env steps count every sampled environment step (training, "
                                  "fine-tuning, AE data, expert training); the experts' "
                                  "return-evaluation rollouts are not counted"]}
    report["bags"] = list(ledger.bags)
    report["experts"] = ledger.expert_report()
    report["notes"] = list(dict.fromkeys(ledger.notes))
    report["work"] = ledger.work
    clean = _jsonable(report)
    tmp = ledger.out / "report.json.tmp"
    tmp.write_text(json.dumps(clean, indent=1, allow_nan=False))
    tmp.replace(ledger.out / "report.json")
    (ledger.out / "REPORT.md").write_text(render_markdown(clean))
    return clean


def failed_parts(report: Mapping[str, Any]) -> list:
    """Names of the parts of ``report`` that raised."""
    return [p for p in PARTS if isinstance(report.get(p), Mapping) and "error" in report[p]]


#: a value for a markdown cell (aedist_ros.experiments.markdown.fmt)
_f = fmt


def _md_tables(tab: Mapping[str, Any], mode: str) -> list:
    sc = tab["seed_comparison"]
    L = []
    rt, pt = sc["seed_rows_table"][-1], sc["seed_pair_table"][-1]
    L += [f"Meta-policy: {tab['meta_policy']['source']}; D_i = {tab['score_on']} rollouts; "
          f"{tab['steps']} fine-tuning steps, {tab['trajs_per_task']} trajectories per step, "
          f"horizon {tab['horizon']}.", "",
          f"**Table {rt}** (rows: lower AEDist first; jumpstart and asymptotic performance are "
          "with minus without transfer; total reward is the area under the with-transfer "
          "curve over fine-tuning steps)", "",
          "| task | AEDist (ours) | AEDist (seed) | jumpstart (ours) | jumpstart (seed) | "
          "asymptotic (ours) | asymptotic (seed) | total reward (ours) | total reward (seed) "
          "| total-reward difference (ours) | transfer ratio with/without (ours) |",
          "|---|---|---|---|---|---|---|---|---|---|---|"]
    for o, s in zip(sc["our_rows"], sc["seed_rows"]):
        L.append(f"| {o['task']} | {_f(o['aedist'])} | {s['aedist']} | {_f(o['jumpstart'])} | "
                 f"{s['jumpstart']} | {_f(o['asymptotic'])} | {s['asymptotic']} | "
                 f"{_f(o['total_reward'])} | {s['total_reward']} | "
                 f"{_f(o['total_reward_difference'])} | {_f(o['transfer_ratio'])} |")
    op, sp = sc["our_pair"], sc["seed_pair"]
    if op:
        L += ["", f"**Table {pt}** (lower-AEDist task minus higher-AEDist task; transfer ratio = "
              "total reward of the lower-AEDist task over the higher's)", "",
              "| | jumpstart delta | asymptotic delta | total reward delta | transfer ratio |",
              "|---|---|---|---|---|",
              f"| ours | {_f(op['jumpstart_delta'])} | {_f(op['asymptotic_delta'])} | "
              f"{_f(op['total_reward_delta'])} | {_f(op['transfer_ratio_raw'])} (raw), "
              f"{_f(op['transfer_ratio_shift'])} (shift) |",
              f"| seed | {sp['jumpstart_delta']} | {sp['asymptotic_delta']} | "
              f"{sp['total_reward_delta']} | {sp['transfer_ratio']} |"]
        if op.get("ratio_note_raw"):
            L += ["", f"Raw ratio note: {op['ratio_note_raw']}"]
    if sc["checks"]:
        L += ["", "| claim of the seed's table | seed | ours | agree |", "|---|---|---|---|"]
        for k, c in sc["checks"].items():
            L.append(f"| {k.replace('_', ' ')} | {_f(c['seed'])} | {_f(c['ours'])} | "
                     f"{'yes' if c['agree'] else '**no**'} |")
    for note in tab.get("notes", []):
        L += ["", f"Note: {note}"]
    L += ["", f"![{'Figure 2' if mode == 'vanilla' else 'Figure 3'}]({tab['figure']})", ""]
    return L


def _md_skipped(sec: Mapping[str, Any]) -> list:
    L = [f"Skipped: {sec['reason']}", ""]
    if sec.get("traceback"):
        L += ["```"] + list(sec["traceback"]) + ["```", ""]
    return L


def _md_header(rep: Mapping[str, Any]) -> list:
    """The title and the warnings (smoke, incomplete, failed parts)."""
    L = [f"# Reproduction of the seed paper: preset `{rep['preset']}`", ""]
    if rep.get("smoke"):
        L += ["> **Smoke run: these numbers are NOT evidence.** The smoke preset runs the whole "
              "pipeline with tiny budgets (a few meta-iterations, short horizons, small "
              "networks, 'experts' trained for a couple of TRPO iterations, which makes them a "
              "cheap proxy rather than experts). It checks that every part runs end to end; "
              "nothing below says anything about AEDist or MAML.", ""]
    if not rep.get("complete", True):
        L += ["> **Incomplete: the run is still going or was interrupted.** Parts marked 'not "
              "run yet' have no results.", ""]
    failed = failed_parts(rep)
    if failed:
        L += [f"> **Part(s) {', '.join(failed)} failed**; their error is below and in "
              "report.json.", ""]
    return L


def _md_run(rep: Mapping[str, Any]) -> list:
    """The run: command, seeds, machine, budgets, meta-policies, experts, notes."""
    L: list = []
    m = rep["machine"]
    b = rep["budget"]
    alt = rep["command"].replace("reproduce ", "python -m aedist_ros.experiments.reproduce ", 1)
    desc = (rep.get("config") or {}).get("description")
    L += ["## Run", ""] + ([f"- preset: {desc}"] if desc else []) + [
          f"- command: `{rep['command']}` (without the console script: `{alt}`)",
          f"- seeds: {rep['seeds']}",
          f"- machine: {m['machine']} ({m['processor'] or 'cpu'}), {m['cpus']} CPU cores, no "
          f"GPU, load average at start {m['load_average_at_start']}; python {m['python']}, "
          f"torch {m['torch']}, mujoco {m['mujoco']}",
          f"- wall time: {b['wall_s_total']:.1f} s in total; per part: "
          + ", ".join(f"{k} {v:.1f} s" for k, v in b["wall_s"].items()),
          f"- environment steps: {b['env_steps_total']} in total; per part: "
          + ", ".join(f"{k} {v}" for k, v in b["env_steps"].items()),
          "- meta-policies: " + "; ".join(
              f"{k}: {v['source']}" + (
                  f" ({v['checkpoint_training']['iterations']} iterations, "
                  f"{v['checkpoint_training']['env_steps']} env steps, "
                  f"{_f(v['checkpoint_training']['wall_s'], '.0f')} s of training before this "
                  "run)" if v.get("checkpoint_training") else "")
              for k, v in b["meta_policies"].items()),
          f"- heavy artefacts (runs, expert cache, bags): `{rep['work']}`"]
    if rep.get("expected_wall_time"):
        L.append(f"- expected wall time of this preset: {rep['expected_wall_time']}")
    L.append("")
    for fam, e in rep.get("experts", {}).items():
        used = (f"; {e['n_used']} used ({e['n_trained_here']} trained in this run), "
                f"{e['training_env_steps_used']} env steps of training in all"
                if e.get("n_used") else "")
        L.append(f"- experts {fam}: {e['iterations']} TRPO iterations x {e['trajs_per_task']} "
                 f"trajectories, horizon {e['horizon']}, hidden {e['hidden_sizes']}, lookup "
                 f"{e['lookup']}{used}"
                 + (" (**cheap proxy, not experts**)" if e["proxy"] else ""))
    if rep.get("notes"):
        L += ["", "Notes:"] + [f"- {n}" for n in rep["notes"]]
    return L


def _md_seed_tables_note(rep: Mapping[str, Any]) -> list:
    """How the seed's own tables fit together (read from the paper)."""
    L: list = []
    L += ["", "## Seed tables: how they fit together", "",
          "Checking the seed's own numbers: Table 2's deltas are Table 3's rows subtracted "
          "(asymptotic 197.33 - (-16.53) = 213.86, total reward 88522.4 - (-17584.2) = "
          "106106.6, ratio 88522.4 / -17584.2 = -5.03, reported as 5.03) and Table 4's are "
          "Table 1's (82.86 - 93.87 = -11.01, 11067.9 - 10655 = 412.9, ratio 1.039); the "
          "jumpstart deltas match neither (21.48 vs 22.86, 304.85 vs 345.96). The captions of "
          "Tables 2 and 4 look swapped, and the 5.03 ratio has a negative denominator. In "
          "Table 1 the lower-AEDist task has the LOWER asymptotic performance (82.86 < 93.87), "
          "against the text's claim. The comparisons below pair our vanilla run with Tables 1 "
          "and 2 and our guided run with Tables 3 and 4, as labelled in the seed.", ""]
    return L


def _md_guided_maml(g: Mapping[str, Any]) -> list:
    """Part 3: AEDist-guided MAML and mutual guidance."""
    L: list = []
    L += [f"{g['iterations']} meta-iterations each, seed {g['seed']}, same config. Curve: "
          f"{g['curve_definition']}.", "",
          "| run | first | final (mean of last 10 %) | best | mean | area | source |",
          "|---|---|---|---|---|---|---|"]
    for mode, s in g["summary"].items():
        L.append(f"| {mode} | {_f(s.get('first'))} | {_f(s.get('final_mean_last_10pct'))} | "
                 f"{_f(s.get('best'))} | {_f(s.get('mean'))} | {_f(s.get('area'))} | "
                 f"{g['sources'].get(mode, '')} |")
    L += ["", f"Seed's claim: {g['seed_claim']}."]
    for mode, d in g["deltas"].items():
        verdict = "agrees" if d["below_vanilla_at_end"] else "**disagrees**"
        L.append(f"- {mode}: final minus vanilla {_f(d['final_minus_vanilla'])}, area minus "
                 f"vanilla {_f(d['area_minus_vanilla'])}: {verdict} with the seed.")
    L += [""] + [f"![figure]({f})" for f in g["figures"]] + [""]
    return L


def _md_many_tasks(mt: Mapping[str, Any]) -> list:
    """Part 4a: the many-task correlations."""
    L: list = []
    L += [f"Spearman rho between each distance (meta-policy -> task) and each transfer "
          f"metric, over the target tasks of a group, with a {int(mt['ci'] * 100)} % "
          f"bootstrap interval ({mt['bootstrap']} resamples over tasks); seeds "
          f"{mt['seeds']}. The seed's hypothesis predicts a negative rho for jumpstart, "
          "asymptotic performance, total-reward difference and transfer ratio, and a "
          "positive one for the transfer loss (R_expert - R after 1 step). Values below are "
          "on the seed-averaged distances and metrics; per-seed values are in report.json.",
          ""]
    for gname, gr in mt["groups"].items():
        L += [f"### group `{gname}` ({len(gr['tasks'])} tasks: "
              + ", ".join(gr["labels"]) + ")", "",
              "| metric | " + " | ".join(mt["transfer_metrics"]) + " |",
              "|---|" + "---|" * len(mt["transfer_metrics"])]
        for k in mt["metrics"]:
            cells = []
            for tm in mt["transfer_metrics"]:
                c = gr["mean"]["correlations"][k][tm]
                acr = gr["rho_across_seeds"][k][tm]
                cells.append(f"{_f(c['rho'], '.2f')} [{_f(c['low'], '.2f')}, "
                             f"{_f(c['high'], '.2f')}] {c['verdict']}; seeds "
                             f"{_f(acr['mean'], '.2f')}±{_f(acr['std'], '.2f')}")
            L.append(f"| {k} | " + " | ".join(cells) + " |")
        L.append("")
    for pooled in (mt.get("pooled", {}), mt.get("pooled_by_family", {})):
        if "correlations" not in pooled:
            continue
        L += [f"Pooled over {pooled['n_tasks']} tasks ({pooled['note']}):", "",
              "| metric | " + " | ".join(mt["transfer_metrics"]) + " |",
              "|---|" + "---|" * len(mt["transfer_metrics"])]
        for k in mt["metrics"]:
            cells = [f"{_f(c['rho'], '.2f')} [{_f(c['low'], '.2f')}, {_f(c['high'], '.2f')}]"
                     f" {c['verdict']}" for c in (pooled["correlations"][k][tm]
                                                  for tm in mt["transfer_metrics"])]
            L.append(f"| {k} | " + " | ".join(cells) + " |")
        L.append("")
    if mt.get("figure"):
        L += [f"![many tasks]({mt['figure']})", ""]
    return L


def _md_incline_study(ic: Mapping[str, Any]) -> list:
    """Part 4b: the incline study's matrices, correlation, clusters."""
    L: list = []
    names = [f"{v:g}" for v in ic["inclines"]]
    L += [f"Inclines {names} degrees; {ic['definition']}.", "",
          f"Mean over seeds, relative return after {ic['eval_steps']} step(s) "
          "(row a = source expert, column b = target incline):", "",
          "| a \\ b | " + " | ".join(names) + " |", "|---" * (len(names) + 1) + "|"]
    for nm, row in zip(names, ic["mean_relative_k"]):
        L.append(f"| {nm} | " + " | ".join(_f(v, ".3g") for v in row) + " |")
    L += ["", f"{ic['metric']} distance matrix (mean over seeds):", "",
          "| a \\ b | " + " | ".join(names) + " |", "|---" * (len(names) + 1) + "|"]
    for nm, row in zip(names, ic["mean_aedist"]):
        L.append(f"| {nm} | " + " | ".join(_f(v, ".3g") for v in row) + " |")
    c = ic["mean_correlation"]
    L += ["", f"Spearman rho (off-diagonal pairs, seed means): {_f(c['rho'], '.3f')} "
          f"[{_f(c['low'], '.3f')}, {_f(c['high'], '.3f')}], n = {c['n']}: {c['verdict']} "
          "(expected negative: larger distance, worse transfer). Per seed: "
          + "; ".join(f"seed {s['seed']}: {_f(s['correlation_k']['rho'], '.3f')} "
                      f"({s['correlation_k']['verdict']})" for s in ic["per_seed"]) + ".",
          "", f"Clusters ({ic['n_clusters']}) from the AEDist matrix: "
          f"{ic['clusters'].get('aedist')}; from the transfer matrix: "
          f"{ic['clusters']['transfer']}; same partition: "
          f"{_f(ic['clusters']['same_partition'])}.", ""]
    L += [f"![incline figure]({f})" for f in ic["figures"]] + [""]
    return L


def _md_bags(rep: Mapping[str, Any]) -> list:
    """The bags behind the results and how to rescore them."""
    L: list = []
    L += ["## Bags", "",
          "The rollouts behind each result (codec layout on `/aedist/transition`; task id and "
          "policy tag meta / adapted / random / expert in the label). Bags are not committed; "
          "rerun the command above to regenerate them, then rescore one with the listed "
          "command.", "", "| bag | section | transitions | MB | rescore |",
          "|---|---|---|---|---|"]
    for bg in rep.get("bags", []):
        L.append(f"| `{bg['path']}` | {bg['section']} | {bg['messages']} | "
                 f"{bg['bytes'] / 1e6:.2f} | `{bg['score_bag']}` |")
    return L


#: the parts' sections of REPORT.md: part, heading, what renders a part that ran
PART_SECTIONS = (
    ("vanilla", "1. Vanilla AEDist after MAML (Tables 1-2, Figure 2)",
     lambda sec: _md_tables(sec, "vanilla")),
    ("guided_ae", "2. AEDist guided by empirical transfer metrics (Tables 3-4, Figure 3)",
     lambda sec: _md_tables(sec, "guided_ae")),
    ("guided_maml", "3. AEDist-guided MAML and mutual guidance (Figures 4-5)", _md_guided_maml),
    ("many_tasks", "4a. Many tasks: distance metrics vs transfer metrics", _md_many_tasks),
    ("incline_study", "4b. Tensegrity incline study", _md_incline_study))


def render_markdown(rep: Mapping[str, Any]) -> str:
    """REPORT.md from a report dict."""
    L: list = _md_header(rep) + _md_run(rep) + _md_seed_tables_note(rep)
    for part, heading, render in PART_SECTIONS:
        sec = rep.get(part, {})
        L += [f"## {heading}", ""] + (_md_skipped(sec) if sec.get("skipped") else render(sec))
    L += _md_bags(rep)
    L += ["", "Every number is in `report.json`."]
    return "\n".join(L) + "\n"
