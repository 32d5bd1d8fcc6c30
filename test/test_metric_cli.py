"""The aedist_score command line (score and matrix)."""
import json

import pytest
import torch

from aedist_ros.metric.cli import main
from aedist_ros.metric.synthetic import linear_family

torch.set_num_threads(1)


@pytest.fixture()
def files(tmp_path):
    paths = {}
    for name, th, seed in (("a", 0.0, 1), ("a2", 0.0, 2), ("b", 2.0, 3)):
        ts = linear_family(th, seed=seed, n_episodes=8, horizon=30, task_id=name)
        paths[name] = str(ts.save_npz(tmp_path / f"{name}.npz"))
    return paths


def test_score_json_and_markdown(files, tmp_path, capsys):
    rc = main(["score", "--kind", "rbm", "--source", files["a"], "--target", files["a2"],
               files["b"], "--set", "epochs=15", "--set", "n_hidden=16",
               "--save-model", str(tmp_path / "m.safetensors")])
    assert rc == 0
    out = json.loads(capsys.readouterr().out)
    assert out["kind"] == "rbm" and out["source"] == "a" and out["config"]["epochs"] == 15
    t = out["targets"]
    assert t["a2"]["status"] == "ok" and t["a2"]["value"] < t["b"]["value"]
    assert (tmp_path / "m.safetensors").exists()
    cfg = tmp_path / "cfg.yaml"
    cfg.write_text("epochs: 2\nhidden: [16]\nlatent: 4\n")
    rc = main(["score", "--source", files["a"], "--target", files["b"], "--config", str(cfg),
               "--format", "markdown", "--out", str(tmp_path / "t.md")])
    assert rc == 0
    md = (tmp_path / "t.md").read_text()
    assert "| task | distance | n | status |" in md and "| b |" in md


def test_matrix_writes_json_md_png(files, tmp_path, capsys):
    out = tmp_path / "out"
    rc = main(["matrix", "--kind", "rbm", files["a"], files["a2"], files["b"],
               "--out-dir", str(out), "--set", "epochs=20", "--set", "batch_size=32",
               "--clusters", "2"])
    assert rc == 0
    obj = json.loads((out / "matrix.json").read_text())
    assert obj["names"] == ["a", "a2", "b"] and len(obj["matrix"]) == 3
    assert obj["clusters"]["a"] == obj["clusters"]["a2"] != obj["clusters"]["b"]
    assert (out / "matrix.md").read_text().count("\n") >= 5
    for png in ("matrix.png", "dendrogram.png"):
        assert (out / png).read_bytes()[:4] == b"\x89PNG"
    assert "wrote" in capsys.readouterr().out


def test_cli_errors(files, tmp_path, capsys):
    assert main(["score", "--source", str(tmp_path / "none.npz"), "--target",
                 files["b"]]) == 2
    assert "no TransitionSet file" in capsys.readouterr().err
    assert main(["score", "--source", files["a"], "--target", files["b"],
                 "--set", "bogus=1"]) == 2
    assert "unknown config key(s) ['bogus']" in capsys.readouterr().err
    assert main(["score", "--source", files["a"], "--target", files["b"],
                 "--set", "novalue"]) == 2
    assert "key=value" in capsys.readouterr().err
    assert main(["matrix", files["a"], files["a"], "--out-dir", str(tmp_path)]) == 2
    assert "--names" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["score", "--kind", "pca", "--source", files["a"], "--target", files["b"]])
