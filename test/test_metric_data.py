"""TransitionSet and Standardizer: validation, selection, splits, rollouts, npz files."""
import numpy as np
import pytest

from aedist_ros.metric import Standardizer, TransitionSet
from aedist_ros.metric.synthetic import linear_family


def _set(n=10, ds=3, da=2, **kw):
    rng = np.random.default_rng(0)
    return TransitionSet(s=rng.normal(size=(n, ds)), a=rng.normal(size=(n, da)),
                         s_next=rng.normal(size=(n, ds)), **kw)


def test_basic_shapes_and_broadcast_task_id():
    ts = _set(task_id="fwd")
    assert len(ts) == 10 and ts.ds == 3 and ts.da == 2 and ts.tuple_dim == 8
    assert ts.tuples().shape == (10, 8)
    np.testing.assert_array_equal(ts.tuples()[:, 3:5], ts.a)
    assert list(ts.task_id) == ["fwd"] * 10
    assert ts.tasks == ["fwd"]
    np.testing.assert_array_equal(ts.step, np.arange(10))
    np.testing.assert_array_equal(ts.episode, np.zeros(10))


def test_dim_names_default_and_from_metadata():
    ts = _set(ds=2, da=1)
    assert ts.dim_names == ["s[0]", "s[1]", "a[0]", "s_next[0]", "s_next[1]"]
    ts = _set(ds=2, da=1, metadata={"obs_names": ["x", "v"], "act_names": ["f"]})
    assert ts.dim_names == ["s.x", "s.v", "a.f", "s_next.x", "s_next.v"]
    with pytest.raises(ValueError, match="obs_names.*3 names.*2 dims"):
        _set(ds=2, da=1, metadata={"obs_names": ["x", "v", "w"]})


def test_shape_mismatch_names_both_shapes():
    rng = np.random.default_rng(0)
    with pytest.raises(ValueError, match=r"s_next shape \(5, 4\).*s shape \(5, 3\)"):
        TransitionSet(s=rng.normal(size=(5, 3)), a=rng.normal(size=(5, 1)),
                      s_next=rng.normal(size=(5, 4)))
    with pytest.raises(ValueError, match=r"a \(6, 1\).*s \(5, 3\)"):
        TransitionSet(s=rng.normal(size=(5, 3)), a=rng.normal(size=(6, 1)),
                      s_next=rng.normal(size=(5, 3)))
    with pytest.raises(ValueError, match="2-D"):
        TransitionSet(s=np.zeros(5), a=np.zeros((5, 1)), s_next=np.zeros(5))
    with pytest.raises(ValueError, match=r"task_id.*\(5,\)"):
        TransitionSet(s=np.zeros((5, 1)), a=np.zeros((5, 1)), s_next=np.zeros((5, 1)),
                      task_id=["a", "b"])
    with pytest.raises(TypeError, match="integers"):
        TransitionSet(s=np.zeros((2, 1)), a=np.zeros((2, 1)), s_next=np.zeros((2, 1)),
                      episode=np.array([0.5, 1.0]))


def test_nonfinite_rows_rejected_with_count_and_dropped():
    rng = np.random.default_rng(1)
    s = rng.normal(size=(20, 2))
    a = rng.normal(size=(20, 1))
    s2 = rng.normal(size=(20, 2))
    s[3, 0] = np.nan
    a[7, 0] = np.inf
    s2[7, 1] = -np.inf
    s2[11, 0] = np.nan
    with pytest.raises(ValueError, match="3 of 20 transition rows contain NaN or inf"):
        TransitionSet(s=s, a=a, s_next=s2)
    dirty = TransitionSet(s=s, a=a, s_next=s2, allow_nonfinite=True)
    clean, dropped = dirty.drop_nonfinite()
    assert dropped == 3 and len(clean) == 17
    assert np.isfinite(clean.tuples()).all()
    assert 3 not in clean.step and 7 not in clean.step and 11 not in clean.step
    with pytest.raises(ValueError, match="3 of 20 rows"):
        dirty.check_finite()


def test_concat_select_subset():
    a = _set(n=4, task_id="a")
    b = _set(n=6, task_id="b")
    ab = TransitionSet.concat([a, b])
    assert len(ab) == 10 and ab.tasks == ["a", "b"]
    assert len(ab.select("b")) == 6 and len(ab.select(["a", "b"])) == 10
    with pytest.raises(ValueError, match=r"unknown task id\(s\) \['c'\]"):
        ab.select("c")
    with pytest.raises(ValueError, match="ds and da must match"):
        TransitionSet.concat([a, _set(n=3, ds=4)])
    with pytest.raises(ValueError, match="at least one"):
        TransitionSet.concat([])


def test_split_by_episode_per_task():
    ts = TransitionSet.concat([linear_family(0.0, n_episodes=10, horizon=5, task_id="x"),
                               linear_family(1.0, n_episodes=4, horizon=5, task_id="y")])
    tr, ho = ts.split_indices(0.25, rng=3)
    assert len(np.intersect1d(tr, ho)) == 0 and len(tr) + len(ho) == len(ts)
    keys_tr = set(zip(ts.task_id[tr], ts.episode[tr]))
    keys_ho = set(zip(ts.task_id[ho], ts.episode[ho]))
    assert not keys_tr & keys_ho  # no episode on both sides
    assert {t for t, _ in keys_ho} == {"x", "y"}  # every task is represented
    assert len({e for t, e in keys_ho if t == "x"}) == round(0.25 * 10)
    tr2, ho2 = ts.split_indices(0.25, rng=3)
    np.testing.assert_array_equal(ho, ho2)
    train, held = ts.split(0.0)
    assert len(held) == 0 and len(train) == len(ts)
    with pytest.raises(ValueError, match=r"\[0, 1\)"):
        ts.split(1.0)


def test_split_single_episode_holds_out_tail():
    ts = _set(n=20)
    tr, ho = ts.split_indices(0.2)
    np.testing.assert_array_equal(ho, np.arange(16, 20))


def test_from_rollouts_array_list_and_mask():
    rng = np.random.default_rng(0)
    obs = rng.normal(size=(6, 3, 2))  # T=5, B=3
    act = rng.normal(size=(5, 3, 1))
    rew = rng.normal(size=(5, 3))
    ts = TransitionSet.from_rollouts(obs, act, task_id="t", rewards=rew)
    assert len(ts) == 15
    row = 5 + 2  # episode 1, step 2
    assert ts.episode[row] == 1 and ts.step[row] == 2
    np.testing.assert_array_equal(ts.s[row], obs[2, 1])
    np.testing.assert_array_equal(ts.s_next[row], obs[3, 1])
    np.testing.assert_array_equal(ts.a[row], act[2, 1])
    assert ts.reward[row] == rew[2, 1]
    mask = np.ones((5, 3), dtype=bool)
    mask[3:, 0] = False
    assert len(TransitionSet.from_rollouts(obs, act, mask=mask)) == 13
    lst = TransitionSet.from_rollouts([obs[:, 0], obs[:4, 1]], [act[:, 0], act[:3, 1]])
    assert len(lst) == 8 and list(np.unique(lst.episode)) == [0, 1]
    with pytest.raises(ValueError, match=r"actions shape \(4, 3, 1\).*obs shape \(6, 3, 2\)"):
        TransitionSet.from_rollouts(obs, act[:4])


def test_npz_round_trip_and_errors(tmp_path):
    ts = linear_family(0.3, n_episodes=3, horizon=4, seed=2)
    ts.metadata["obs_names"] = ["p0", "p1", "p2", "p3"]
    ts.reward = np.arange(len(ts), dtype=float)
    p = ts.save_npz(tmp_path / "t.npz")
    back = TransitionSet.load_npz(p)
    np.testing.assert_array_equal(back.tuples(), ts.tuples())
    np.testing.assert_array_equal(back.task_id, ts.task_id)
    np.testing.assert_array_equal(back.episode, ts.episode)
    np.testing.assert_array_equal(back.reward, ts.reward)
    assert back.metadata == ts.metadata and back.dim_names == ts.dim_names
    with pytest.raises(FileNotFoundError, match="no TransitionSet file"):
        TransitionSet.load_npz(tmp_path / "missing.npz")
    np.savez(tmp_path / "bad.npz", s=np.zeros((2, 2)))
    with pytest.raises(ValueError, match="lacks array"):
        TransitionSet.load_npz(tmp_path / "bad.npz")
    bad = _set(metadata={"f": object()})
    with pytest.raises(TypeError, match="JSON"):
        bad.save_npz(tmp_path / "x.npz")


def test_standardizer_uses_source_statistics_and_constant_dims():
    rng = np.random.default_rng(0)
    src = np.column_stack([rng.normal(5.0, 2.0, 1000), np.full(1000, 3.0)])
    st = Standardizer.fit(src)
    z = st.transform(src, dtype=np.float64)
    np.testing.assert_allclose(z[:, 0].mean(), 0.0, atol=1e-9)
    np.testing.assert_allclose(z[:, 0].std(), 1.0, atol=1e-9)
    assert list(st.constant) == [False, True] and st.scale[1] == 1.0
    tgt = np.array([[9.0, 3.5]])
    np.testing.assert_allclose(st.transform(tgt, np.float64),
                               [[(9.0 - st.mean[0]) / st.scale[0], 0.5]])
    back = Standardizer.from_dict(st.to_dict())
    np.testing.assert_array_equal(back.mean, st.mean)
    np.testing.assert_array_equal(back.scale, st.scale)
    np.testing.assert_allclose(st.inverse_transform(z), src, atol=1e-9)
    with pytest.raises(ValueError, match=r"\(N, 2\)"):
        st.transform(np.zeros((3, 3)))
    with pytest.raises(ValueError, match="finite"):
        Standardizer.fit(np.array([[np.nan]]))
