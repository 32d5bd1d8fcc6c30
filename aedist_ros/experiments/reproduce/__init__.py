"""Reproduce the seed paper's results end to end, and go beyond them (``reproduce``).

One command runs every experiment of the seed paper's section 3 and the future work of its
section 4 on the project's own code (ROS-free cores; bags are written with the project's
:class:`~aedist_ros.bag.writer.BagWriter`):

1. **Vanilla AEDist after MAML** (seed section 3.2, Tables 1-2, Figure 2). A MAML meta-policy
   on ``ant_direction`` (trained here, or loaded with ``--checkpoint``). For the two target
   tasks (direction +1 and -1): AEDist from :func:`~aedist_ros.learn.algorithm1.vanilla_aedist`
   (an autoencoder trained on meta-policy rollouts ``D`` over p(T), scored on each task's
   ``D_i``: the expert's rollouts, or the adapted meta-policy's with
   ``aedist.score_on: adapted``); learning curves with transfer (fine-tuning the meta-policy,
   K vanilla policy-gradient steps with fresh rollouts each,
   :func:`~aedist_ros.learn.adapt.adaptation_returns`) and without (a random initialisation
   of the same architecture, same budget, same rollout noise); the Taylor & Stone metrics per
   task (:func:`~aedist_ros.learn.transfer.compare`) and between the two tasks
   (:func:`~aedist_ros.learn.transfer.compare_pair`, task a = the lower AEDist); Figure 2.
2. **AEDist guided by empirical transfer metrics** (3.3, Tables 3-4, Figure 3): the same with
   the autoencoder of a ``guided_ae`` training run (Algorithm 1 lines 4, 11, 13, 14 via
   :func:`~aedist_ros.learn.algorithm1.make_hooks`; ``R_expert`` from the expert library).
3. **AEDist-guided MAML and mutual guidance** (3.4-3.5, Figures 4-5): one-shot (1-step)
   post-adaptation returns over meta-iterations, from the trainers' curve rows, for vanilla
   MAML, ``aedist_guided_maml`` and ``mutual`` at the same budget and seed.
4. **Beyond the paper**:

   * *many tasks*: AEDist (and RBMDist, VAEDist, recurrent AEDist on the same pairs) from the
     meta-policy to N target tasks (Ant directions and velocities from the Ant meta-policy;
     tensegrity inclines from a tensegrity meta-policy), against each task's transfer metrics
     (jumpstart, asymptotic performance, total-reward difference, transfer ratio, transfer
     loss); Spearman rank correlations with a seeded bootstrap 95 % interval over tasks, per
     seed and on the seed-averaged values;
   * *tensegrity incline study* (the seed's section 4): a transfer matrix over an incline
     sweep (the expert trained on incline a, adapted for ``eval_steps`` steps on incline b,
     minus b's own expert after the same steps), the AEDist matrix
     (:func:`~aedist_ros.experiments.sanity.cross_matrix`: AE on held-in episodes of a,
     scored on held-out episodes of b), their correlation, task clusters and a dendrogram;
   * *bags*: the rollouts behind every result as rosbag2 (MCAP) bags, transitions in the
     codec layout on ``/aedist/transition`` (task id and policy tag in the label), so
     ``score_bag`` can rescore them.

Outputs (``--out DIR``): ``report.json`` (every number), ``REPORT.md`` (tables, figure links,
the exact command, seeds, budgets, machine, comparison with the seed), PNG figures. Heavy
artefacts (training runs with checkpoints, the expert cache, bags) go to ``--work DIR``
(default ``<out>/work``).

Presets: ``params/reproduce/<name>.yaml`` (``yaml.safe_load``; every key is a field of the
section specs in :mod:`.presets`, unknown keys are errors). ``smoke`` runs the whole pipeline with
tiny budgets in minutes (its numbers are not evidence); ``full`` holds the report-scale
settings. See ``docs/reproduce.md``.

Command line::

    reproduce --preset smoke --out results/reproduce_smoke
    reproduce --preset full --out results/reproduce_full --work runs/reproduce_full \
        --experts runs/experts \
        --checkpoint runs/ant_direction_mb10_s0/checkpoints/best.safetensors \
        --checkpoint runs/ant_direction_mb10_s1/checkpoints/best.safetensors
    reproduce ... --resume    # continue: keep finished parts, resume MAML runs
    # options: --work DIR, --experts DIR, --tensegrity-checkpoint P (repeatable),
    #          --seeds 0 1 2, --parts vanilla guided_ae ..., --set section.key=value,
    #          --executor {ray,direct}, --address HOST:PORT, --num-cpus N

The trainings (a meta-policy per seed, an expert per task) and the parts are jobs of one graph
(:mod:`.jobs`), run on a local Ray by default, on a cluster with ``--address`` (or
``RAY_ADDRESS``), or in this process with ``--executor direct``; finished jobs are cached by
content in ``<work>/jobs``.

Modules: :mod:`.presets` (the preset specs and loader), :mod:`.runstate` (the run, its
meta-policies, run directories), :mod:`.parts` (the seed paper's parts 1-3),
:mod:`.parts_beyond` (part 4), :mod:`.statistics`, :mod:`.plots`, :mod:`.report` (report.json
and REPORT.md), :mod:`.resume` (what ``--resume`` keeps), :mod:`.jobs` (the job graph) and
:mod:`.cli` (``reproduce``); bags are written by
:mod:`aedist_ros.ros.episode_bag`.
"""
from __future__ import annotations

from aedist_ros.experiments.reproduce.presets import (GROUP_FAMILIES, PARTS, SCORE_ON,
                                                      LEARNER_STEPS, TRANSFER_METRICS,
                                                      METRIC_KINDS,
                                                      REPORT_FORMAT, ReproduceConfigError,
                                                      ReproduceConfigTypeError, MetaSection,
                                                      ExpertsSection, TransferSection,
                                                      AEDistSection, GuidedSection,
                                                      ManyTasksSection, InclineSection,
                                                      BagsSection, SECTIONS, ReproduceConfig,
                                                      a1_config, available_presets,
                                                      apply_overrides, load_reproduce_config,
                                                      guided_maml_config, section_tasks)
from aedist_ros.experiments.reproduce.runstate import (meta_run_dir,
                                                       guided_run_dir, derive_seed, task_id,
                                                       TapSampler, MetaPolicy, Run,
                                                       load_meta_checkpoint, RUN_TAG_FILE,
                                                       VANILLA_TAG, run_tag, read_run_tag,
                                                       write_run_tag, train_meta)
from aedist_ros.experiments.reproduce.resume import previous_report
from aedist_ros.experiments.reproduce.statistics import (spearman_bootstrap)
from aedist_ros.experiments.reproduce.plots import (plot_transfer_curves, plot_guided_curves,
                                                    plot_scatter)
from aedist_ros.experiments.reproduce.report import (SEED_TABLES, failed_parts, render_markdown)
from aedist_ros.experiments.reproduce.parts import (transfer_block, transfer_reports,
                                                    vanilla_scores, part_tables, seed_comparison,
                                                    part_guided_maml)
from aedist_ros.experiments.reproduce.parts_beyond import (part_many_tasks, part_incline_study)
from aedist_ros.experiments.reproduce.jobs import build_jobs
from aedist_ros.experiments.reproduce.cli import (run_reproduce, build_parser, main)

__all__ = [
    "GROUP_FAMILIES", "PARTS", "SCORE_ON", "LEARNER_STEPS", "TRANSFER_METRICS", "METRIC_KINDS",
    "REPORT_FORMAT",
    "ReproduceConfigError", "ReproduceConfigTypeError", "MetaSection", "ExpertsSection",
    "TransferSection", "AEDistSection", "GuidedSection", "ManyTasksSection", "InclineSection",
    "BagsSection", "SECTIONS", "ReproduceConfig", "a1_config", "available_presets",
    "apply_overrides", "load_reproduce_config", "guided_maml_config", "section_tasks",
    "meta_run_dir", "guided_run_dir", "derive_seed", "task_id", "TapSampler",
    "MetaPolicy", "Run", "load_meta_checkpoint", "RUN_TAG_FILE", "VANILLA_TAG", "run_tag",
    "read_run_tag", "write_run_tag", "train_meta", "previous_report", "spearman_bootstrap",
    "plot_transfer_curves", "plot_guided_curves", "plot_scatter", "SEED_TABLES", "failed_parts",
    "render_markdown", "transfer_block", "transfer_reports", "vanilla_scores", "part_tables",
    "seed_comparison", "part_guided_maml", "part_many_tasks", "part_incline_study",
    "build_jobs", "run_reproduce", "build_parser", "main"
]
