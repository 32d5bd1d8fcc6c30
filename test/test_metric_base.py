"""The shared TransferMetric interface, checked for every kind (ae, vae, recurrent, rbm)."""
import json
import os

import numpy as np
import pytest
import torch

from aedist_ros.metric import (AEDist, DistanceResult, NotFittedError, RBMDist, TransferMetric,
                               TransitionSet, load_metric, make_metric, metric_kinds)
from aedist_ros.metric.synthetic import linear_family

torch.set_num_threads(1)

FAST = {
    "ae": dict(latent=6, hidden=(32,), epochs=8, batch_size=64),
    "vae": dict(latent=6, hidden=(32,), epochs=8, batch_size=64),
    "recurrent": dict(window=4, hidden=16, latent=6, epochs=3, batch_size=64),
    "rbm": dict(n_hidden=16, epochs=8),
}
KINDS = list(FAST)


@pytest.fixture(scope="module")
def data():
    return {"src": linear_family(0.0, n_episodes=12, horizon=40, seed=1),
            "tgt": linear_family(0.8, n_episodes=6, horizon=40, seed=2)}


@pytest.fixture(scope="module")
def fitted(data):
    return {k: make_metric(k, **cfg).fit(data["src"]) for k, cfg in FAST.items()}


def test_registry_lists_all_kinds():
    assert set(KINDS) <= set(metric_kinds())


@pytest.mark.parametrize("kind", KINDS)
def test_same_seed_identical_different_seed_differs(kind, data, fitted):
    again = make_metric(kind, **FAST[kind]).fit(data["src"])
    np.testing.assert_array_equal(again.per_sample(data["tgt"]),
                                  fitted[kind].per_sample(data["tgt"]))
    assert again.score(data["tgt"]).value == fitted[kind].score(data["tgt"]).value
    other = make_metric(kind, **FAST[kind]).fit(data["src"], seed=7)
    assert other.score(data["tgt"]).value != fitted[kind].score(data["tgt"]).value


@pytest.mark.parametrize("kind", KINDS)
def test_score_does_not_depend_on_row_order(kind, data, fitted):
    m = fitted[kind]
    tgt = data["tgt"]
    perm = np.random.default_rng(0).permutation(len(tgt))
    shuffled = tgt.subset(perm)
    r0, r1 = m.score(tgt), m.score(shuffled)
    assert r0.ok and r1.ok and r0.n == r1.n
    assert r1.value == pytest.approx(r0.value, rel=1e-6)
    np.testing.assert_allclose(r1.per_dim, r0.per_dim, rtol=1e-5)
    p0, p1 = m.per_sample(tgt), m.per_sample(shuffled)
    if kind == "recurrent":  # windows come out sorted by (task, episode, step)
        np.testing.assert_allclose(p1, p0, rtol=1e-5)
    else:
        np.testing.assert_allclose(p1, p0[perm], rtol=1e-5)


@pytest.mark.parametrize("kind", KINDS)
def test_batched_scoring_matches_single_batch(kind, data, fitted):
    m = fitted[kind]
    full = m.per_sample(data["tgt"])
    orig = m.config.score_batch_size
    try:
        m.set_scoring(score_batch_size=7)
        np.testing.assert_allclose(m.per_sample(data["tgt"]), full, rtol=1e-5)
    finally:
        m.set_scoring(score_batch_size=orig)


@pytest.mark.parametrize("kind", KINDS)
def test_value_is_mean_of_per_sample_and_per_dim_shape(kind, data, fitted):
    m = fitted[kind]
    r = m.score(data["tgt"])
    assert r.kind == kind and r.status == "ok" and r.message == ""
    assert r.value == pytest.approx(float(np.mean(m.per_sample(data["tgt"]))), rel=1e-9)
    assert r.per_dim.shape == (m.input_dim,) and len(r.dim_names) == m.input_dim
    if kind != "vae":  # vae 'recon' too: the per-dim mean equals the value
        assert float(r.per_dim.mean()) == pytest.approx(r.value, rel=1e-5)
    d = r.to_dict()
    json.dumps(d)
    assert len(r.top_dims(3)) == 3


@pytest.mark.parametrize("kind", KINDS)
def test_insufficient_data_is_reported_not_nan(kind, data, fitted):
    m = fitted[kind]
    empty = data["tgt"].subset(np.zeros(0, dtype=int))
    r = m.score(empty)
    assert r.status == "insufficient_data" and r.value is None and r.per_dim is None
    assert r.n == 0 and "min_samples=32" in r.message
    assert m.per_sample(empty).shape == (0,)
    few = data["tgt"].subset(np.arange(10))
    r = m.score(few)
    assert r.status == "insufficient_data" and r.value is None and not r.ok
    try:
        assert m.set_scoring(min_samples=5).score(few).ok
    finally:
        m.set_scoring(min_samples=32)
    with pytest.raises(ValueError, match="min_samples must be"):
        m.set_scoring(min_samples=0)


@pytest.mark.parametrize("kind", KINDS)
def test_dimension_mismatch_names_both_shapes(kind, data, fitted):
    rng = np.random.default_rng(0)
    bad = TransitionSet(s=rng.normal(size=(50, 6)), a=rng.normal(size=(50, 2)),
                        s_next=rng.normal(size=(50, 6)))
    with pytest.raises(ValueError, match=r"\(50, 14\).*\(480, 10\)"):
        fitted[kind].score(bad)
    with pytest.raises(ValueError, match=r"\(50, 14\).*\(480, 10\)"):
        fitted[kind].per_sample(bad)


def test_nonfinite_target_rejected_with_count(data, fitted):
    tgt = data["tgt"]
    s = tgt.s.copy()
    s[:4, 0] = np.nan
    dirty = TransitionSet(s=s, a=tgt.a, s_next=tgt.s_next, allow_nonfinite=True)
    with pytest.raises(ValueError, match="target: 4 of 240 rows contain NaN or inf"):
        fitted["ae"].score(dirty)
    with pytest.raises(ValueError, match="source: 4 of 240 rows"):
        make_metric("ae").fit(dirty)
    with pytest.raises(TypeError, match="TransitionSet"):
        fitted["ae"].score(tgt.tuples())


def test_arrays_mutated_after_construction_still_checked(data, fitted):
    tgt = data["tgt"].subset(np.arange(100))
    tgt.s_next[[3, 50], 1] = np.nan  # bypasses the constructor's check
    with pytest.raises(ValueError, match="target: 2 of 100 rows contain NaN or inf"):
        fitted["ae"].score(tgt)
    huge = data["tgt"].subset(np.arange(100))
    huge.s[0, 0] = 1e300  # finite, but inf once standardised to float32
    with pytest.raises(FloatingPointError, match="1 per-sample errors overflowed"):
        fitted["ae"].per_sample(huge)


def test_not_fitted_errors(data, tmp_path):
    m = make_metric("ae")
    assert not m.is_fitted and m.input_dim is None
    with pytest.raises(NotFittedError, match="not fitted"):
        m.score(data["tgt"])
    with pytest.raises(NotFittedError, match="unfitted"):
        m.save(tmp_path / "x.safetensors")


@pytest.mark.parametrize("kind", KINDS)
def test_save_load_round_trip_identical(kind, data, fitted, tmp_path):
    m = fitted[kind]
    path = m.save(tmp_path / f"{kind}.safetensors")
    with open(path + ".json") as fh:
        side = json.load(fh)
    assert side["kind"] == kind and side["config"]["seed"] == 0
    back = load_metric(path)
    assert type(back) is type(m) and back.config == m.config
    np.testing.assert_array_equal(back.per_sample(data["tgt"]), m.per_sample(data["tgt"]))
    assert back.score(data["tgt"]).value == m.score(data["tgt"]).value
    assert back.dim_names == m.dim_names and back.history == m.history


def test_save_load_then_warm_start_continues_identically(data, tmp_path):
    a = make_metric("ae", **FAST["ae"]).fit(data["src"])
    path = a.save(tmp_path / "a.safetensors")
    b = TransferMetric.load(path)
    a.fit(data["src"], warm_start=True, epochs=2)
    b.fit(data["src"], warm_start=True, epochs=2)
    np.testing.assert_array_equal(a.per_sample(data["tgt"]), b.per_sample(data["tgt"]))


def test_load_errors(fitted, tmp_path):
    path = fitted["rbm"].save(tmp_path / "r.safetensors")
    assert isinstance(RBMDist.load(path), RBMDist)
    with pytest.raises(ValueError, match="holds a 'rbm' metric, not 'ae'"):
        AEDist.load(path)
    with pytest.raises(FileNotFoundError, match="no saved metric"):
        load_metric(tmp_path / "nope.safetensors")
    junk = tmp_path / "junk.safetensors"
    junk.write_bytes(b"not a safetensors file at all")
    with pytest.raises(ValueError, match="not a safetensors metric file"):
        load_metric(junk)


def test_make_metric_rejects_unknown_kind_and_keys():
    with pytest.raises(ValueError, match=r"unknown metric kind 'pca'; allowed kinds: \['ae'"):
        make_metric("pca")
    with pytest.raises(ValueError, match=r"unknown config key\(s\) \['hiden'\].*allowed keys"):
        make_metric("ae", hiden=(8,))
    with pytest.raises(ValueError, match="unknown config key"):
        make_metric("rbm", latent=4)
    with pytest.raises(ValueError, match=r"lr must be a finite number in \(0"):
        make_metric("ae", lr=-1.0)
    with pytest.raises(ValueError, match="activation must be one of"):
        make_metric("ae", activation="sigmoidish")
    with pytest.raises(ValueError, match="distance must be one of"):
        make_metric("vae", distance="kl")
    with pytest.raises(ValueError, match="epochs must be an integer >= 1"):
        make_metric("rbm", epochs=True)
    with pytest.raises(ValueError, match="window must be an integer >= 1"):
        make_metric("recurrent", window=0)
    with pytest.raises(ValueError, match="device must be"):
        make_metric("ae", device="tpu9")
    cfg = AEDist(latent=3).config
    assert AEDist(cfg).config == cfg and AEDist({"latent": 3}).config.latent == 3
    assert make_metric("ae", hidden=[16, 8]).config.hidden == (16, 8)


def test_sample_weight_validation(data):
    m = make_metric("ae", **FAST["ae"])
    n = len(data["src"])
    for w, msg in [(-np.ones(n), "negative"), (np.zeros(n), "all zero"),
                   (np.full(n, np.nan), "NaN/inf"), (np.ones(n - 1), rf"shape \({n},\)"),
                   (np.array(["a"] * n), "numeric")]:
        with pytest.raises((ValueError, TypeError), match=msg):
            m.fit(data["src"], sample_weight=w)


def test_fit_arguments_validation(data):
    with pytest.raises(ValueError, match="either rng or seed"):
        make_metric("ae").fit(data["src"], rng=1, seed=2)
    with pytest.raises(ValueError, match="epochs must be"):
        make_metric("ae").fit(data["src"], epochs=0)
    with pytest.raises(ValueError, match="at least 2"):
        make_metric("ae").fit(data["src"].subset([0]))
    with pytest.raises(ValueError, match=r"latent \(10\) must be smaller"):
        make_metric("ae", latent=10).fit(data["src"])
    rec = make_metric("recurrent", **FAST["recurrent"])
    with pytest.raises(ValueError, match="training window"):
        rec.fit(data["src"].subset(np.arange(3)))
    assert not rec.is_fitted and rec.input_dim is None  # a failed fit leaves nothing behind


@pytest.mark.parametrize("kind", KINDS)
def test_warm_start_continues_and_keeps_standardizer(kind, data):
    m = make_metric(kind, **FAST[kind], patience=0).fit(data["src"], epochs=2)
    std = m.standardizer
    m.fit(data["tgt"], warm_start=True, epochs=2)
    assert m.standardizer is std and len(m.history) == 4
    assert [h["fit"] for h in m.history] == [0, 0, 1, 1]
    rng = np.random.default_rng(0)
    other = TransitionSet(s=rng.normal(size=(50, 3)), a=rng.normal(size=(50, 2)),
                          s_next=rng.normal(size=(50, 3)))
    with pytest.raises(ValueError, match=r"source tuples have shape \(50, 8\)"):
        m.fit(other, warm_start=True)


def test_fit_leaves_global_rng_untouched(data):
    torch_state = torch.get_rng_state()
    np_state = np.random.get_state()[1].copy()
    for kind in KINDS:
        make_metric(kind, **dict(FAST[kind], epochs=1)).fit(data["src"])
    assert torch.equal(torch.get_rng_state(), torch_state)
    np.testing.assert_array_equal(np.random.get_state()[1], np_state)


def test_early_stopping_and_history(data):
    m = make_metric("ae", **dict(FAST["ae"], epochs=200, patience=2, min_delta=0.5))
    m.fit(data["src"])
    assert len(m.history) < 200  # stopped early: a 50% relative gain per epoch is not kept up
    assert all(h["val_loss"] is not None for h in m.history)
    best = min(h["val_loss"] for h in m.history)
    held = data["src"].subset(m.val_rows_)
    assert np.mean(m.per_sample(held)) == pytest.approx(best, rel=1e-5)
    assert isinstance(m.score(held), DistanceResult)
    assert os.fspath(repr(m)).startswith("AEDist(fitted")
