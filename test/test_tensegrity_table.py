"""scripts/tensegrity_locomotion_table.py: adaptation seeds averaged, and the one-step share
per seed with its interval (synthetic rows; the evaluation itself is evaluate_steps')."""
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "scripts"))
import tensegrity_locomotion_table as tab  # noqa: E402


def run(speeds):
    return {str(k): {"speed_bar_lengths_s": v, "speed_m_s": 1.5 * v, "distance_m": 45.0 * v,
                     "return": 10.0 * v, "nan": False, "sampled_return": None,
                     "sampled_speed_bar_lengths_s": None} for k, v in enumerate(speeds)}


def test_one_seed_keeps_the_earlier_column_layout():
    col = tab.meta_column([run([0.1, 0.2, 0.3, 0.4])], [0])
    assert set(col) == {"0", "1", "2", "3"}
    assert col["1"]["speed_bar_lengths_s"] == 0.2


def test_seeds_are_averaged_and_kept():
    a, b = run([0.0, 0.2, 0.1, 0.1]), run([0.0, 0.6, 0.1, 0.3])
    b["2"]["nan"] = True
    col = tab.meta_column([a, b], [0, 1000])
    assert col["1"]["speed_bar_lengths_s"] == pytest.approx(0.4)
    assert col["1"]["sampled_return"] is None
    assert col["2"]["nan"] and not col["1"]["nan"]
    assert col["by_seed"] == [a, b] and col["adapt_seeds"] == [0, 1000]


def test_seed_spread_is_each_seeds_share_with_a_t_interval():
    key = "meta:m"
    # two inclines, expert mean 1.0; seed 0 closes (0.5 - 0) / 1 = 0.5, seed 1000 0.25
    rows = [{key: tab.meta_column([run([0.0, 0.6, 0, 0]), run([0.0, 0.2, 0, 0])], [0, 1000])},
            {key: tab.meta_column([run([0.0, 0.4, 0, 0]), run([0.0, 0.3, 0, 0])], [0, 1000])}]
    got = tab.seed_spread(rows, key, 1.0, [0, 1000])
    assert got["share_by_seed"] == pytest.approx([0.5, 0.25])
    assert got["share_seed_mean"] == pytest.approx(0.375)
    se = np.std([0.5, 0.25], ddof=1) / np.sqrt(2)
    assert got["share_seed_standard_error"] == pytest.approx(se)
    lo, hi = got["share_seed_ci95"]
    assert lo < 0.25 and hi > 0.5 and (lo + hi) / 2 == pytest.approx(0.375)


def test_bad_adapt_seeds_is_one_line_and_exit_2(capsys):
    with pytest.raises(SystemExit) as e:
        tab.main(["--only-meta", "x", "--adapt-seeds", "0"])
    assert e.value.code == 2
    assert "--adapt-seeds must be >= 1, got 0" in capsys.readouterr().err


def test_the_cache_keeps_each_run_and_reuses_it(tmp_path, monkeypatch):
    meta = tmp_path / "m.safetensors"
    meta.write_bytes(b"weights")
    calls = []

    def fake_steps(ckpt, env, task, kwargs, steps, episodes, seed=0):
        calls.append((task, seed))
        return [{"mean": {"speed_bar_lengths_s": 0.1 * k, "speed_m_s": 0.0, "distance_m": 0.0,
                          "return": 0.0, "nan": False}} for k in range(steps + 1)]

    monkeypatch.setattr(tab, "evaluate_steps", fake_steps)
    cache = tmp_path / "cache"
    cache.mkdir()
    first = tab.adapt_run(12.5, meta, 3, 1000, str(cache))
    assert calls == [("tensegrity_incline:incline=12.5", 1000)]
    assert tab.adapt_run(12.5, meta, 3, 1000, str(cache)) == first and len(calls) == 1
    tab.adapt_run(12.5, meta, 3, 0, str(cache))       # another seed: a new run
    meta.write_bytes(b"other weights")                # another checkpoint: a new run
    tab.adapt_run(12.5, meta, 3, 1000, str(cache))
    assert len(calls) == 3 and len(list(cache.glob("*.json"))) == 3


def test_more_seeds_compute_only_the_runs_the_table_lacks(tmp_path, monkeypatch):
    out = tmp_path / "res"
    (out / "meta").mkdir(parents=True)
    meta = out / "meta" / "m.safetensors"
    meta.write_bytes(b"weights")
    calls = []

    def fake_steps(ckpt, env, task, kwargs, steps, episodes, seed=0):
        calls.append(seed)
        return [{"mean": {"speed_bar_lengths_s": 0.1 * k + seed / 1e4, "speed_m_s": 0.0,
                          "distance_m": 0.0, "return": 0.0, "nan": False}}
                for k in range(steps + 1)]

    monkeypatch.setattr(tab, "evaluate_steps", fake_steps)
    monkeypatch.setattr(tab, "write_markdown", lambda out, table: None)
    monkeypatch.setattr(tab, "meta_summary", lambda rows, m: {})
    table = {"episodes": 3, "rows": [{"incline_deg": 5.0}]}
    (out / "table.json").write_text(tab.json.dumps(table))
    args = ["--out", str(out), "--only-meta", "m", "--inclines", "5"]
    assert tab.main(args + ["--adapt-seeds", "2"]) == 0 and calls == [0, 1000]
    first = tab.json.loads((out / "table.json").read_text())["rows"][0]["meta:m"]
    assert tab.main(args + ["--adapt-seeds", "3"]) == 0 and calls == [0, 1000, 2000]
    col = tab.json.loads((out / "table.json").read_text())["rows"][0]["meta:m"]
    assert col["by_seed"][:2] == first["by_seed"] and col["adapt_seeds"] == [0, 1000, 2000]
    meta.write_bytes(b"retrained")                    # another checkpoint: every seed again
    assert tab.main(args + ["--adapt-seeds", "2"]) == 0 and calls[3:] == [0, 1000]


def test_first_seed_starts_the_seeds_and_a_single_fresh_seed_keeps_its_number(tmp_path,
                                                                              monkeypatch):
    out = tmp_path / "res"
    (out / "meta").mkdir(parents=True)
    (out / "meta" / "m.safetensors").write_bytes(b"weights")
    calls = []

    def fake_steps(ckpt, env, task, kwargs, steps, episodes, seed=0):
        calls.append(seed)
        return [{"mean": {"speed_bar_lengths_s": 0.1 * k, "speed_m_s": 0.0, "distance_m": 0.0,
                          "return": 0.0, "nan": False}} for k in range(steps + 1)]

    monkeypatch.setattr(tab, "evaluate_steps", fake_steps)
    monkeypatch.setattr(tab, "write_markdown", lambda out, table: None)
    monkeypatch.setattr(tab, "meta_summary", lambda rows, m: {})
    (out / "table.json").write_text(tab.json.dumps({"episodes": 3,
                                                    "rows": [{"incline_deg": 5.0}]}))
    args = ["--out", str(out), "--only-meta", "m", "--inclines", "5", "--first-seed", "10000"]
    assert tab.main(args) == 0 and calls == [10000]
    col = tab.json.loads((out / "table.json").read_text())["rows"][0]["meta:m"]
    assert col["adapt_seeds"] == [10000]           # not mistaken for seed 0 on reuse
    assert tab.main(args + ["--adapt-seeds", "2"]) == 0 and calls == [10000, 11000]


def test_paired_share_differences_per_seed(tmp_path, capsys):
    summary = {"a": {"adapt_seeds": [0, 1000, 2000], "share_by_seed": [0.6, 0.7, 0.5]},
               "b": {"adapt_seeds": [0, 1000, 2000], "share_by_seed": [0.5, 0.5, 0.5]},
               "c": {"adapt_seeds": [1, 2, 3], "share_by_seed": [0.1, 0.1, 0.1]}}
    got = tab.paired_share(summary, "a", "b")
    assert got["difference_by_seed"] == pytest.approx([0.1, 0.2, 0.0])
    assert got["mean"] == pytest.approx(0.1) and got["ci95"][0] < 0.0 < got["ci95"][1]
    with pytest.raises(ValueError, match="different seeds"):
        tab.paired_share(summary, "a", "c")
    out = tmp_path / "res"
    out.mkdir()
    (out / "table.json").write_text(tab.json.dumps({"episodes": 3, "rows": [],
                                                    "meta_summary": summary}))
    assert tab.main(["--out", str(out), "--paired", "a", "b"]) == 0
    assert "a - b" in tab.json.loads((out / "table.json").read_text())["paired"]
    assert "| a | b | 3 | +0.100" in (out / "table.md").read_text()
    assert tab.main(["--out", str(out), "--paired", "a", "zz"]) == 2
    err = capsys.readouterr().err
    assert "--paired a zz: both need" in err and len(err.strip().splitlines()) == 1


def test_heldout_check_summarises_like_the_table(tmp_path, monkeypatch, capsys):
    import shutil
    import tensegrity_heldout as ho
    res = tmp_path / "res"
    (res / "meta").mkdir(parents=True)
    src = Path(__file__).resolve().parents[1] / "results/tensegrity_locomotion/meta"
    for m in ("a", "b"):
        shutil.copy(src / "warmstart_es.safetensors", res / "meta" / f"{m}.safetensors")

    def fake_run(inc, meta, episodes, seed, cache=None):
        gain = 0.6 if meta.stem == "a" else 0.5
        return run([0.0, gain + seed / 1e6, 0.0, 0.0])
    monkeypatch.setattr(tab, "adapt_run", fake_run)
    monkeypatch.setattr(tab, "experts_by_incline", lambda out, found: {})
    monkeypatch.setattr(tab, "searched_gaits", lambda out: {})
    monkeypatch.setattr(ho, "expert_row", lambda inc, out, ex, ep: {"speed_bar_lengths_s": 1.0})
    out = tmp_path / "heldout.json"
    args = ["--results", str(res), "--metas", "a", "b", "--inclines", "3", "19",
            "--adapt-seeds", "3", "--paired", "a", "b", "--out", str(out)]
    assert ho.main(args) == 0
    got = tab.json.loads(out.read_text())
    assert got["meta_summary"]["a"]["share_by_seed"] == pytest.approx([0.61, 0.611, 0.612])
    assert got["paired"]["a - b"]["mean"] == pytest.approx(0.1)
    assert "## a: 0-3 adaptation steps (ES (sigma 0.15" in out.with_suffix(".md").read_text()
    assert ho.main(args) == 0                        # its own file: replaced
    other = tmp_path / "other.json"
    other.write_text("{}")
    with pytest.raises(SystemExit):
        ho.main(args[:-1] + [str(other)])
    assert "was not written by this script" in capsys.readouterr().err
