"""Pairwise matrices, clustering, plots and Markdown/JSON export."""
import json

import numpy as np
import pytest
import torch

from aedist_ros.metric import DistanceResult
from aedist_ros.metric.matrix import (cluster_tasks, pairwise_matrix, pairwise_scores,
                                      plot_dendrogram, plot_matrix, symmetrize_matrix,
                                      to_json, to_markdown)
from aedist_ros.metric.synthetic import linear_family

torch.set_num_threads(1)

RBM = dict(n_hidden=32, epochs=20, batch_size=32)
PNG = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def tasks():
    return {"t0": linear_family(0.0, seed=1, n_episodes=12, task_id="t0"),
            "t0b": linear_family(0.1, seed=2, n_episodes=12, task_id="t0b"),
            "t2": linear_family(2.0, seed=3, n_episodes=12, task_id="t2"),
            "t2b": linear_family(2.1, seed=4, n_episodes=12, task_id="t2b")}


@pytest.fixture(scope="module")
def matrix(tasks):
    return pairwise_matrix(tasks, kind="rbm", config=RBM, seed=0)


def test_matrix_layout_and_diagonal(matrix, tasks):
    names, m = matrix
    assert names == list(tasks) and m.shape == (4, 4) and np.isfinite(m).all()
    other = {0: [2, 3], 1: [2, 3], 2: [0, 1], 3: [0, 1]}
    for i in range(4):  # a source reconstructs itself better than the far cluster
        assert m[i, i] < 0.7 * min(m[i, other[i]])
    assert m[0, 1] < m[0, 2] and m[2, 3] < m[2, 0]


def test_same_seed_same_matrix(matrix, tasks):
    _, again = pairwise_matrix(tasks, kind="rbm", config=RBM, seed=0)
    np.testing.assert_array_equal(again, matrix[1])


def test_clusters_follow_dynamics(matrix):
    names, m = matrix
    lab = cluster_tasks(m, names, n_clusters=2)
    assert lab["t0"] == lab["t0b"] and lab["t2"] == lab["t2b"] and lab["t0"] != lab["t2"]
    assert len(set(cluster_tasks(m, names, threshold=0.0).values())) == 4
    assert len(set(cluster_tasks(m, names, n_clusters=1).values())) == 1
    for sym in ("mean", "max"):
        lab = cluster_tasks(m, names, n_clusters=2, symmetrize=sym, method="complete")
        assert lab["t0"] == lab["t0b"] != lab["t2"]
    with pytest.raises(ValueError, match="exactly one of n_clusters or threshold"):
        cluster_tasks(m, names)
    with pytest.raises(ValueError, match=r"n_clusters must be an integer in \[1, 4\]"):
        cluster_tasks(m, names, n_clusters=9)
    with pytest.raises(ValueError, match="method must be one of"):
        cluster_tasks(m, names, n_clusters=2, method="ward2")


def test_symmetrize_excess_definition():
    m = np.array([[1.0, 3.0], [2.0, 0.5]])
    d = symmetrize_matrix(m)
    # 0.5 * (3 + 2) - 0.5 * (1 + 0.5) = 1.75
    np.testing.assert_allclose(d, [[0.0, 1.75], [1.75, 0.0]])
    np.testing.assert_allclose(symmetrize_matrix(m, "mean"), [[0.0, 2.5], [2.5, 0.0]])
    np.testing.assert_allclose(symmetrize_matrix(m, "max"), [[0.0, 3.0], [3.0, 0.0]])
    with pytest.raises(ValueError, match="NaN/inf"):
        symmetrize_matrix(np.array([[1.0, np.nan], [1.0, 1.0]]))
    with pytest.raises(ValueError, match="square"):
        symmetrize_matrix(np.zeros((2, 3)))
    with pytest.raises(ValueError, match="symmetrize must be one of"):
        symmetrize_matrix(m, "min")


def test_plots_are_png(matrix, tmp_path):
    names, m = matrix
    p = plot_matrix(m, names, tmp_path / "m.png")
    assert open(p, "rb").read(8) == PNG
    m2 = m.copy()
    m2[0, 1] = np.nan  # missing cell annotated n/a, still plots
    assert open(plot_matrix(m2, names, tmp_path / "m2.png"), "rb").read(8) == PNG
    d = plot_dendrogram(m, names, tmp_path / "d.png")
    assert open(d, "rb").read(8) == PNG


def test_markdown_and_json(matrix, tmp_path):
    names, m = matrix
    md = to_markdown(m, names)
    lines = md.strip().splitlines()
    assert lines[0].startswith("| source \\ target | t0 | t0b")
    assert len(lines) == 2 + 4 and lines[2].startswith("| t0 | ")
    obj = json.loads(to_json(m, names, path=tmp_path / "m.json", kind="rbm"))
    assert obj["names"] == names and obj["kind"] == "rbm"
    assert obj["matrix"][0][0] == pytest.approx(m[0, 0])
    assert json.loads((tmp_path / "m.json").read_text()) == obj
    nan = np.array([[1.0, np.nan], [0.5, 1.0]])
    assert json.loads(to_json(nan, ["a", "b"]))["matrix"][0][1] is None
    assert "n/a" in to_markdown(nan, ["a", "b"])
    res = DistanceResult(value=None, per_dim=None, dim_names=[], n=3,
                         status="insufficient_data")
    table = {"a": 1.23456, "b": res}
    assert to_markdown(table).splitlines()[2:] == ["| a | 1.235 |", "| b | n/a |"]
    nested = {"a": {"ae": 1.0, "rbm": 2.0}, "b": {"ae": 3.0}}
    assert to_markdown(nested).splitlines()[3] == "| b | 3 | n/a |"
    assert json.loads(to_json(table))["tasks"]["b"]["status"] == "insufficient_data"
    with pytest.raises(TypeError, match="matrix"):
        to_markdown("nope")


def test_insufficient_cells_warn_and_are_nan(tasks):
    small = {"big": tasks["t0"], "tiny": tasks["t2"].subset(np.arange(10))}
    with pytest.warns(UserWarning, match=r"2 matrix cell\(s\) have insufficient data"):
        names, m, res = pairwise_scores(small, kind="rbm", config=dict(RBM, epochs=2))
    assert np.isnan(m[0, 1]) and res["big"]["tiny"].status == "insufficient_data"
    assert np.isnan(m[1, 1]) and np.isfinite(m[1, 0])  # a 10-row source still fits


def test_held_out_diagonal(tasks):
    two = {k: tasks[k] for k in ("t0", "t2")}
    _, m_in = pairwise_matrix(two, kind="rbm", config=RBM)
    _, m_ho = pairwise_matrix(two, kind="rbm", config=RBM, diagonal="held_out")
    np.testing.assert_array_equal(m_in[0, 1], m_ho[0, 1])
    assert m_ho[0, 0] != m_in[0, 0] and m_ho[0, 0] < m_ho[0, 1]
    with pytest.raises(ValueError, match="diagonal must be"):
        pairwise_matrix(two, diagonal="none")
    with pytest.raises(ValueError, match="non-empty dict"):
        pairwise_matrix({})
