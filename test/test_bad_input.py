"""The bad-input corpus: every executable, every class of user error (types, ranges, unknown
and typo'd names, params files that do not parse or configure no node, cross checks,
unusable bags, unusable outputs). Each case must give exit code 2 (or the code it lists), one
error line naming the problem (the expected text), no traceback, nothing written into its
working directory (inputs untouched) and nothing published.

Most cases call the console script's ``main(argv)`` in this process, one after the other
(the node executables validate their ROS arguments before ``rclpy.init``, so nothing is
started; ``Publisher.publish`` is watched). :data:`PROCESS_CASES` run the real console
scripts as processes, in parallel, on this run's isolated ROS domain (graph_utils).
"""
from __future__ import annotations

import contextlib
import hashlib
import importlib
import io
import json
import os
import shutil
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest

import graph_utils
from graph_utils import run_exe

#: console script -> module with its main()
ENTRY = {
    "sim_node": "aedist_ros.nodes.sim_node", "policy_node": "aedist_ros.nodes.policy_node",
    "aedist_node": "aedist_ros.nodes.aedist_node",
    "recorder_node": "aedist_ros.nodes.recorder_node", "bringup": "aedist_ros.nodes.bringup",
    "replay_bag": "aedist_ros.nodes.replay_bag", "watch_scores": "aedist_ros.nodes.watch_scores",
    "score_bag": "aedist_ros.tools.score_bag", "bag_info": "aedist_ros.bag.reader",
    "reindex_bag": "aedist_ros.bag.recover", "train_maml": "aedist_ros.learn.train",
    "adapt_maml": "aedist_ros.learn.adapt", "train_experts": "aedist_ros.learn.experts",
    "aedist_score": "aedist_ros.metric.cli", "main_job": "aedist_ros.tools.main_job",
    "tensegrity_demo": "aedist_ros.sim.gait", "reproduce": "aedist_ros.experiments.reproduce",
    "aedist_sanity": "aedist_ros.experiments.sanity",
}
#: executables whose main() takes the whole argv (program name first, rclpy style)
WITH_PROG = {"sim_node", "policy_node", "aedist_node", "recorder_node"}
CK = "--checkpoint=ckpt.safetensors"


def _c(exe, args, expect, rc=2):
    return (exe, list(args), expect, rc)


def ros(*args):
    return ["--ros-args", *args]


CASES = {
    # ---- sim_node: one type error per parameter type, ranges, names, files, cross checks
    "sim_type_int": _c("sim_node", ros("-p", "horizon:=abc"), "'horizon'='abc': expected an "
                       "integer"),
    "sim_type_int_float": _c("sim_node", ros("-p", "horizon:=2.5"), "expected an integer"),
    "sim_type_bool": _c("sim_node", ros("-p", "start_paused:=maybe"), "expected a bool"),
    "sim_type_double": _c("sim_node", ros("-p", "action_timeout_s:=fast"),
                          "expected a number"),
    "sim_type_string": _c("sim_node", ros("-p", "mode:=[1, 2]"), "expected a string"),
    "sim_type_str_array": _c("sim_node", ros("-p", "task_ids:=[1, 2]"),
                             "expected a list of strings"),
    "sim_type_scalar_for_array": _c("sim_node", ros("-p", "task_ids:=incline_00"),
                                    "expected a list of strings"),
    "sim_choice": _c("sim_node", ros("-p", "mode:=turbo"), "one of lockstep, free"),
    "sim_fallback_choice": _c("sim_node", ros("-p", "fallback:=random"), "one of zero, hold"),
    "sim_horizon_absurd": _c("sim_node", ros("-p", "horizon:=1000000000000000"),
                             "out of range: allowed an integer in [1, 1000000]"),
    "sim_horizon_zero": _c("sim_node", ros("-p", "horizon:=0"), "in [1, 1000000]"),
    "sim_timeout_negative": _c("sim_node", ros("-p", "action_timeout_s:=-1.0"),
                               "in (0, 3600]"),
    "sim_timeout_zero_int": _c("sim_node", ros("-p", "action_timeout_s:=0"), "in (0, 3600]"),
    "sim_rtf_nan": _c("sim_node", ros("-p", "real_time_factor:=.nan"), "out of range"),
    "sim_seed_negative": _c("sim_node", ros("-p", "seed:=-3"), "'seed'=-3 is out of range"),
    "sim_max_episodes_negative": _c("sim_node", ros("-p", "max_episodes:=-1"), "[0, "),
    "sim_typo_name": _c("sim_node", ros("-p", "horizn:=5"), "did you mean 'horizon'"),
    "sim_unknown_name": _c("sim_node", ros("-p", "warp_speed:=9"),
                           "sim_node has no parameter 'warp_speed'"),
    "sim_other_nodes_name": _c("sim_node", ros("-p", "metric:=ae"),
                               "sim_node has no parameter 'metric'"),
    "sim_unparsable_p": _c("sim_node", ros("-p", "horizon:=[1,"), "does not parse as YAML"),
    "sim_p_without_value": _c("sim_node", ros("-p", "horizon"), "name:=value"),
    "sim_p_node_prefixed": _c("sim_node", ros("-p", "sim_node:horizon:=5"), "node-prefixed"),
    "sim_empty_task_ids": _c("sim_node", ros("-p", "task_ids:=[]", "-p", "task_specs:=[]"),
                             "at least one task"),
    "sim_duplicate_task_ids": _c("sim_node", ros("-p", "task_ids:=[a, a]"),
                                 "task ids must be unique"),
    "sim_bad_task_id": _c("sim_node", ros("-p", "task_ids:=[bad-id]", "-p",
                                          "task_specs:=[point_goal:goal=(1,1)]"),
                          "task id 'bad-id' is invalid"),
    "sim_ids_specs_mismatch": _c("sim_node", ros("-p", "task_ids:=[solo]"),
                                 "task_ids has 1 entries but task_specs has 4"),
    "sim_unknown_family": _c("sim_node", ros("-p", "task_ids:=[a]", "-p",
                                             "task_specs:=[nope:x=1]"), "unknown task family"),
    "sim_env_kwargs_unknown": _c("sim_node", ros("--params-file", "env_unknown.yaml"),
                                 "['frame_skp'] that tensegrity_incline envs do not take"),
    "sim_env_kwargs_duplicate": _c("sim_node", ros("--params-file", "env_duplicate.yaml"),
                                   "duplicate key(s) ['frame_skip']"),
    "sim_env_kwargs_not_json": _c("sim_node", ros("-p", "env_kwargs:=notjson"),
                                  "must be a JSON object string"),
    "sim_env_kwargs_mapping": _c("sim_node", ros("-p", 'env_kwargs:={"frame_skip": 2}'),
                                 "quote JSON object strings"),
    "sim_env_kwargs_bad_value": _c("sim_node", ros("-p", 'env_kwargs:=\'{"frame_skip": 0}\''),
                                   "frame_skip"),
    "sim_params_missing": _c("sim_node", ros("--params-file", "missing.yaml"),
                             "params file 'missing.yaml' is unreadable"),
    "sim_params_yaml_error": _c("sim_node", ros("--params-file", "bad_yaml.yaml"),
                                "is not valid YAML"),
    "sim_params_not_mapping": _c("sim_node", ros("--params-file", "not_mapping.yaml"),
                                 "expected a mapping of node names"),
    "sim_params_no_ros_parameters": _c("sim_node", ros("--params-file", "no_rosparams.yaml"),
                                       "must be a mapping with a 'ros__parameters'"),
    "sim_params_ros_parameters_list": _c("sim_node", ros("--params-file",
                                                         "rosparams_list.yaml"),
                                         "ros__parameters must be a mapping"),
    "sim_params_other_node_only": _c("sim_node", ros("--params-file", "policy_only.yaml"),
                                     "none of its sections ['/**/policy_node'] applies to "
                                     "/sim_node"),
    "sim_params_not_utf8": _c("sim_node", ros("--params-file", "not_utf8.yaml"),
                              "is unreadable"),
    "sim_params_typo_key": _c("sim_node", ros("--params-file", "typo_key.yaml"),
                              "did you mean 'max_episodes'"),
    "sim_params_other_nodes_key": _c("sim_node", ros("--params-file", "other_key.yaml"),
                                     "section '/**/sim_node': sim_node has no parameter "
                                     "'metric'"),
    "sim_params_namespaced_bad_value": _c("sim_node", ros("--params-file", "ns_bad.yaml", "-r",
                                                          "__ns:=/robot1"),
                                          "'horizon'=-5 is out of range"),
    # ---- policy_node
    "policy_no_checkpoint": _c("policy_node", ros(), "'checkpoint'='' is required"),
    "policy_missing_checkpoint": _c("policy_node", ros("-p", "checkpoint:=missing.st"),
                                    "file not found: 'missing.st'"),
    "policy_random_checkpoint": _c("policy_node", ros("-p", "checkpoint:=random.mcap"),
                                   "not a readable safetensors file"),
    "policy_adapt_steps_zero": _c("policy_node", ros("-p", "checkpoint:=ckpt.safetensors",
                                                     "-p", "adapt_steps:=0"), "in [1, 100]"),
    "policy_step_size_zero": _c("policy_node", ros("-p", "checkpoint:=ckpt.safetensors", "-p",
                                                   "adapt_step_size:=0.0"), "in (0, 100]"),
    "policy_type_bool": _c("policy_node", ros("-p", "checkpoint:=ckpt.safetensors", "-p",
                                              "deterministic:=2"), "expected a bool"),
    # ---- aedist_node
    "aedist_metric_choice": _c("aedist_node", ros("-p", "metric:=pca"),
                               "one of ae, vae, recurrent, rbm"),
    "aedist_holdout_above": _c("aedist_node", ros("-p", "holdout_fraction:=1.5"),
                               "in [0, 1]"),
    "aedist_holdout_one": _c("aedist_node", ros("-p", "holdout_fraction:=1.0"),
                             "must be below 1"),
    "aedist_metric_config_value": _c("aedist_node", ros("-p",
                                                        "metric_config:='{\"epochs\": -1}'"),
                                     "epochs must be an integer >= 1"),
    "aedist_metric_config_key": _c("aedist_node", ros("-p",
                                                      "metric_config:='{\"epochz\": 3}'"),
                                   "unknown config key(s) ['epochz']"),
    "aedist_metric_config_list": _c("aedist_node", ros("-p", "metric_config:='[1]'"),
                                    "must be a JSON object string"),
    "aedist_metric_config_for_kind": _c("aedist_node", ros(
        "-p", "metric:=rbm", "-p", "metric_config:='{\"latent\": 4}'"), "for metric kind"),
    "aedist_source_bad": _c("aedist_node", ros("-p", "source:=no-task"),
                            "must be 'meta' or a task id"),
    "aedist_period_zero": _c("aedist_node", ros("-p", "score_period_s:=0"), "in (0, 86400]"),
    "aedist_type_int": _c("aedist_node", ros("-p", "min_source_samples:=abc"),
                          "expected an integer"),
    "aedist_wrong_node_name": _c("aedist_node", ros("-p", "real_time_factor:=2"),
                                 "aedist_node has no parameter 'real_time_factor'"),
    # ---- recorder_node
    "recorder_output_is_file": _c("recorder_node", ros("-p", "output:=a_file"),
                                  "exists and is not a directory"),
    "recorder_output_not_empty": _c("recorder_node", ros("-p", "output:=existing_dir"),
                                    "refusing to overwrite"),
    "recorder_bad_topic": _c("recorder_node", ros("-p", "topics:=['not a topic']"),
                             "is not a valid topic name"),
    "recorder_period_zero": _c("recorder_node", ros("-p", "discovery_period_s:=0.0"),
                               "in (0, 3600]"),
    # ---- bringup
    "bringup_timeout_negative": _c("bringup", [CK, "--timeout", "-5"],
                                   "--timeout -5: must be a number of seconds >= 0"),
    "bringup_scores_json_missing_dir": _c("bringup", [CK, "--scores-json", "nodir/s.json"],
                                          "does not exist; create it first"),
    "bringup_scores_json_exists": _c("bringup", [CK, "--scores-json", "a_file"],
                                     "exists; pass --force"),
    "bringup_scores_json_is_dir": _c("bringup", [CK, "--scores-json", "existing_dir"],
                                     "is a directory"),
    "bringup_no_record_flag": _c("bringup", [CK, "--no-record"],
                                 "unrecognized arguments: --no-record"),
    "bringup_missing_checkpoint": _c("bringup", ["--checkpoint", "missing.st"],
                                     "file not found: "),
    "bringup_params_yaml_error": _c("bringup", [CK, "--params", "bad_yaml.yaml"],
                                    "is not valid YAML"),
    "bringup_params_unknown_name": _c("bringup", [CK, "--params", "no_such_params"],
                                      "params file 'no_such_params' not found"),
    "bringup_params_match_no_node": _c("bringup", [CK, "--params", "typo_sections.yaml"],
                                       "none of its sections"),
    "bringup_source_not_a_task": _c("bringup", [CK, "--params", "bad_source.yaml"],
                                    "'source'='nope' of aedist_node is no task of sim_node"),
    "bringup_typo_p": _c("bringup", [CK, "--ros-args", "-p", "horizn:=3"],
                         "did you mean 'horizon'"),
    "bringup_bad_value_p": _c("bringup", [CK, "--ros-args", "-p", "holdout_fraction:=2.0"],
                              "'holdout_fraction'=2.0 is out of range"),
    "bringup_bag_not_empty": _c("bringup", [CK, "--bag", "existing_dir"],
                                "refusing to overwrite"),
    # ---- replay_bag, watch_scores
    "replay_random_file": _c("replay_bag", ["random.mcap"], "nothing to replay"),
    "replay_ten_bytes": _c("replay_bag", ["bag10"], "nothing to replay"),
    "replay_rate_zero": _c("replay_bag", ["good", "--rate", "0"], "--rate must be a positive"),
    "replay_missing": _c("replay_bag", ["missing_bag"], "cannot open bag"),
    "watch_period_negative": _c("watch_scores", ["--period", "-1"], "--period must be"),
    # ---- score_bag
    "score_random_file": _c("score_bag", ["random.mcap"], "not an MCAP file (bad magic)"),
    "score_random_bag": _c("score_bag", ["bagrand"], "no readable transitions"),
    "score_missing_bag": _c("score_bag", ["missing_bag"], "no bag"),
    "score_params_yaml_error": _c("score_bag", ["good", "--params", "bad_yaml.yaml"],
                                  "is not valid YAML"),
    "score_params_not_mapping": _c("score_bag", ["good", "--params", "not_mapping.yaml"],
                                   "expected a mapping of node names"),
    "score_params_section_list": _c("score_bag", ["good", "--params", "rosparams_list.yaml"],
                                    "ros__parameters must be a mapping"),
    "score_params_no_aedist_section": _c("score_bag", ["good", "--params", "policy_only.yaml"],
                                         "applies to /aedist_node"),
    "score_params_bad_value": _c("score_bag", ["good", "--params", "bad_holdout.yaml"],
                                 "'holdout_fraction'=1.5 is out of range"),
    "score_metric_config_list": _c("score_bag", ["good", "--metric-config", "[1]"],
                                   "must be a JSON object string"),
    "score_metric_config_value": _c("score_bag", ["good", "--metric-config",
                                                  '{"epochs": 0}'], "epochs must be"),
    "score_metric_config_text": _c("score_bag", ["good", "--metric-config", "nope"],
                                   "must be a JSON object string"),
    "score_out_is_file": _c("score_bag", ["good", "--out", "a_file"], "is a file"),
    "score_out_exists": _c("score_bag", ["good", "--out", "existing_dir"],
                           "exists; give a new directory (or --force)"),
    "score_out_below_file": _c("score_bag", ["good", "--out", "a_file/x"],
                               "is a file, not a directory"),
    "score_source_not_in_bag": _c("score_bag", ["good", "--source", "nope"],
                                  "source 'nope' is no task of good"),
    "score_source_invalid": _c("score_bag", ["good", "--source", "bad-id"],
                               "must be 'meta' or a task id"),
    "score_seed_negative": _c("score_bag", ["good", "--seed", "-1"], "'seed'=-1 is out of"),
    # ---- bag_info, reindex_bag
    "info_random_file": _c("bag_info", ["random.mcap"], "not an MCAP file (bad magic)"),
    "info_ten_bytes": _c("bag_info", ["bag10"], "holds no readable MCAP data"),
    "info_random_bag": _c("bag_info", ["bagrand"], "holds no readable MCAP data"),
    "info_bare_ten_bytes": _c("bag_info", ["ten.mcap"], "holds no readable MCAP data"),
    "info_non_utf8_metadata_junk": _c("bag_info", ["badmeta_junk"], "no readable MCAP data"),
    "info_non_utf8_metadata": _c("bag_info", ["badmeta"], "metadata.yaml unreadable", rc=0),
    "info_missing": _c("bag_info", ["missing_bag"], "no bag"),
    "reindex_ten_bytes": _c("reindex_bag", ["bag10"], "nothing to recover"),
    "reindex_random_bag": _c("reindex_bag", ["bagrand"], "nothing to recover"),
    "reindex_not_a_dir": _c("reindex_bag", ["a_file"], "is not a directory"),
    "reindex_missing": _c("reindex_bag", ["missing_bag"], "no bag directory"),
    "reindex_empty_dir": _c("reindex_bag", ["empty_dir"], "holds no .mcap file"),
    # ---- learning and metric tools, main_job
    "aedist_score_random": _c("aedist_score", ["score", "--source", "random.mcap",
                                               "--target", "random.mcap"], "aedist_score: "),
    "aedist_score_missing": _c("aedist_score", ["score", "--source", "m.npz", "--target",
                                                "m.npz"], "no TransitionSet file"),
    "train_maml_preset": _c("train_maml", ["--preset", "nope", "--out", "o"], "unknown preset"),
    "train_maml_out_file": _c("train_maml", ["--preset", "smoke", "--out", "a_file"],
                              "is a file"),
    "train_maml_bad_override": _c("train_maml", ["--preset", "smoke", "--out", "o", "--set",
                                                 "num_iterations=abc"],
                                  "num_iterations must be an integer"),
    "train_maml_preset_yaml_error": _c("train_maml", ["--preset", "bad_yaml.yaml", "--out",
                                                      "o"], "train_maml"),
    "adapt_random_checkpoint": _c("adapt_maml", ["--checkpoint", "random.mcap", "--out", "o"],
                                  "not a readable safetensors file"),
    "experts_family": _c("train_experts", ["--family", "nope", "--cache", "c"],
                         "unknown task family"),
    "experts_cache_file": _c("train_experts", ["--family", "point_goal", "--cache", "a_file"],
                             "is a file"),
    "main_job_out_file": _c("main_job", ["--out", "a_file"], "is a file"),
    "sanity_out_below_file": _c("aedist_sanity", ["--out", "a_file/x"], "is a file"),
    "demo_incline": _c("tensegrity_demo", ["--incline", "99"], "incline must be in [-30, 30]"),
    "reproduce_preset": _c("reproduce", ["--preset", "nope", "--out", "o"],
                           "unknown reproduce preset"),
}

#: cases also run as real processes (console scripts), in parallel
PROCESS_CASES = ["sim_type_int", "sim_unparsable_p", "sim_params_yaml_error",
                 "policy_random_checkpoint", "aedist_metric_config_value",
                 "recorder_output_not_empty", "bringup_scores_json_missing_dir",
                 "bringup_source_not_a_task", "replay_ten_bytes", "score_out_exists",
                 "info_ten_bytes", "reindex_ten_bytes"]

#: topics nothing may be published on (ROS' own parameter events and logs aside)
QUIET_TOPICS = ("/parameter_events", "/rosout")


def _params(doc: dict) -> str:
    return json.dumps({k: {"ros__parameters": v} for k, v in doc.items()})


def _make_fixtures(root):
    """Every input file the cases use, in ``root``."""
    from rclpy.serialization import serialize_message

    from aedist_ros.bag import BagWriter
    from aedist_ros.learn.checkpoint import save_checkpoint
    from aedist_ros.learn.policy import GaussianMLPPolicy
    from aedist_ros.ros import codec, topics as T

    os.makedirs(root)
    w = lambda name, data: open(os.path.join(root, name), "wb").write(  # noqa: E731
        data.encode() if isinstance(data, str) else data)
    save_checkpoint(os.path.join(root, "ckpt.safetensors"),
                    GaussianMLPPolicy(100, 24, hidden=(4,)), {"family": "tensegrity_incline"})
    rng = np.random.default_rng(0)
    w("random.mcap", rng.bytes(300))
    w("ten.mcap", b"\x89MCAP0\r\nxx")
    for name, data in (("bag10", b"\x89MCAP0\r\nxx"), ("bagrand", rng.bytes(300))):
        os.makedirs(os.path.join(root, name))
        w(f"{name}/{name}_0.mcap", data)
    with BagWriter(os.path.join(root, "good")) as bw:
        bw.add_topic(T.full_name(T.TRANSITION), T.F64_ARRAY)
        for i in range(40):
            t = codec.Transition("a" if i % 2 else "b", i // 20, i % 20, 0.05 * i, 0.0, False,
                                 rng.normal(size=3), rng.normal(size=2), rng.normal(size=3),
                                 "meta")
            bw.write(T.full_name(T.TRANSITION), serialize_message(codec.to_msg(
                *codec.encode_transition(t))), 1000 * (i + 1))
    shutil.copytree(os.path.join(root, "good"), os.path.join(root, "badmeta"))
    w("badmeta/metadata.yaml", b"\xff\xfe\x00not utf-8 \xc3\x28")
    shutil.copytree(os.path.join(root, "bagrand"), os.path.join(root, "badmeta_junk"))
    w("badmeta_junk/metadata.yaml", b"\xff\xfe\x00not utf-8")
    os.makedirs(os.path.join(root, "existing_dir"))
    w("existing_dir/keep.txt", "not ours")
    os.makedirs(os.path.join(root, "empty_dir"))
    w("a_file", "a plain file")
    w("bad_yaml.yaml", "/**/sim_node:\n  ros__parameters:\n    horizon: [1\n")
    w("not_mapping.yaml", "[1, 2, 3]\n")
    w("no_rosparams.yaml", "sim_node:\n  horizon: 5\n")
    w("rosparams_list.yaml", "/**:\n  ros__parameters: [1, 2]\n")
    w("not_utf8.yaml", b"/**/sim_node:\n  ros__parameters:\n    mode: \xff\xfe\n")
    w("policy_only.yaml", _params({"/**/policy_node": {"seed": 1}}))
    w("typo_key.yaml", _params({"/**/sim_node": {"max_episode": 3}}))
    w("other_key.yaml", _params({"/**/sim_node": {"metric": "ae"}}))
    w("typo_sections.yaml", _params({"/**/simnode": {"horizon": 3},
                                     "/**/aedistnode": {"seed": 1}}))
    w("ns_bad.yaml", _params({"/robot1/sim_node": {"horizon": -5}}))
    w("env_unknown.yaml", _params({"/**/sim_node": {"env_kwargs": '{"frame_skp": 2}'}}))
    w("env_duplicate.yaml", _params({"/**/sim_node": {
        "env_kwargs": '{"frame_skip": 2, "frame_skip": 3}'}}))
    w("bad_source.yaml", _params({"/**/sim_node": {"task_ids": ["a"], "task_specs": [
        "point_goal:goal=(1,1)"]}, "/**/aedist_node": {"source": "nope"}}))
    w("bad_holdout.yaml", _params({"/**/aedist_node": {"holdout_fraction": 1.5}}))


def _snapshot(root) -> dict:
    out = {}
    for dirpath, dirs, files in os.walk(root):
        rel = os.path.relpath(dirpath, root)
        out[rel + "/"] = None
        for f in files:
            with open(os.path.join(dirpath, f), "rb") as fh:
                out[os.path.join(rel, f)] = hashlib.sha256(fh.read()).hexdigest()
    return out


@pytest.fixture(scope="module")
def fixtures(tmp_path_factory):
    root = str(tmp_path_factory.mktemp("bad_input") / "fixtures")
    _make_fixtures(root)
    return root


def _case_dir(fixtures, base, case):
    d = os.path.join(base, case)
    shutil.copytree(fixtures, d)
    return d


def _check(case, rc, out, err, before, after):
    exe, args, expect, want_rc = CASES[case]
    text = out + err
    assert "Traceback" not in text, text
    assert rc == want_rc, f"{case}: exit {rc}, want {want_rc}\n{text}"
    assert expect in text, f"{case}: {expect!r} not in\n{text}"
    if want_rc == 2:
        lines = [ln for ln in err.splitlines() if ln.strip()]
        own = [ln for ln in lines if not ln.startswith(("usage:", " "))]
        assert len(own) == 1 and expect in own[0], f"{case}: not one error line:\n{err}"
        assert "[INFO]" not in text, f"{case}: a node started:\n{text}"
    assert after == before, f"{case}: files changed: " + str(
        sorted(set(after.items()) ^ set(before.items())))


def _call_main(exe, args):
    """Run ``exe``'s main in this process; its exit code (argparse's SystemExit included)."""
    main = importlib.import_module(ENTRY[exe]).main
    try:
        return main([exe, *args] if exe in WITH_PROG else list(args))
    except SystemExit as exc:
        return exc.code if isinstance(exc.code, int) else 2


def test_corpus_is_large_and_covers_every_executable():
    assert len(CASES) >= 60
    assert {c[0] for c in CASES.values()} == set(ENTRY)


@pytest.fixture(scope="module")
def in_process_results(fixtures, tmp_path_factory):
    """Every case through main() in this process, one after the other (stdout/stderr of the
    process captured at the file-descriptor level, as rclpy's logger writes there)."""
    import tempfile

    import rclpy.executors
    import rclpy.publisher

    base = str(tmp_path_factory.mktemp("in_process"))
    published = []
    orig_publish = rclpy.publisher.Publisher.publish
    orig_spin = rclpy.executors.MultiThreadedExecutor.spin

    def publish(self, msg):
        if self.topic_name not in QUIET_TOPICS:
            published.append(self.topic_name)
        return orig_publish(self, msg)

    def spin(self):   # a case that gets this far started a node: stop it at once
        published.append("<executor spun>")

    rclpy.publisher.Publisher.publish = publish
    rclpy.executors.MultiThreadedExecutor.spin = spin
    results = {}
    cwd = os.getcwd()
    try:
        for case, (exe, args, _, _) in CASES.items():
            d = _case_dir(fixtures, base, case)
            before = _snapshot(d)
            del published[:]
            os.chdir(d)
            with tempfile.TemporaryFile() as fo, tempfile.TemporaryFile() as fe:
                saved = os.dup(1), os.dup(2)
                os.dup2(fo.fileno(), 1)
                os.dup2(fe.fileno(), 2)
                py_out, py_err = io.StringIO(), io.StringIO()
                try:
                    with contextlib.redirect_stdout(py_out), contextlib.redirect_stderr(py_err):
                        rc = _call_main(exe, args)
                finally:
                    os.dup2(saved[0], 1)
                    os.dup2(saved[1], 2)
                    os.close(saved[0])
                    os.close(saved[1])
                    os.chdir(cwd)
                fo.seek(0)
                fe.seek(0)
                out = py_out.getvalue() + fo.read().decode(errors="replace")
                err = py_err.getvalue() + fe.read().decode(errors="replace")
            results[case] = (rc, out, err, before, _snapshot(d), list(published))
    finally:
        rclpy.publisher.Publisher.publish = orig_publish
        rclpy.executors.MultiThreadedExecutor.spin = orig_spin
        os.chdir(cwd)
    return results


@pytest.mark.parametrize("case", sorted(CASES))
def test_bad_input_in_process(case, in_process_results, capsys):
    rc, out, err, before, after, published = in_process_results[case]
    assert not published, f"{case}: published on {published}"
    _check(case, rc, out, err, before, after)


@pytest.fixture(scope="module")
def process_results(fixtures, tmp_path_factory):
    base = str(tmp_path_factory.mktemp("processes"))

    def one(case):
        exe, args, _, _ = CASES[case]
        d = _case_dir(fixtures, base, case)
        before = _snapshot(d)
        res = run_exe(exe, *args, cwd=d, timeout=300, env=graph_utils.ros_env())
        return case, (res.returncode, res.stdout, res.stderr, before, _snapshot(d))

    with ThreadPoolExecutor(max_workers=min(len(PROCESS_CASES), 2 * (os.cpu_count() or 2))) \
            as pool:
        return dict(pool.map(one, PROCESS_CASES))


@pytest.mark.parametrize("case", PROCESS_CASES)
def test_bad_input_as_a_process(case, process_results):
    _check(case, *process_results[case])


def test_score_bag_creates_its_out_and_needs_force_for_an_existing_one(fixtures, tmp_path):
    from aedist_ros.tools.score_bag import main

    bag, out = os.path.join(fixtures, "good"), tmp_path / "deep" / "scores"
    assert main([bag, "--out", str(out), "--no-matrix"]) == 0
    assert sorted(os.listdir(out)) == ["scores.json", "scores.md"]
    assert os.stat(out).st_mode & 0o777 == 0o777 & ~_umask()
    first = (out / "scores.json").read_bytes()
    assert main([bag, "--out", str(out), "--no-matrix", "--seed", "1"]) == 2
    assert (out / "scores.json").read_bytes() == first
    assert main([bag, "--out", str(out), "--no-matrix", "--force"]) == 0
    assert sorted(os.listdir(tmp_path / "deep")) == ["scores"]   # no temporary left


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask
