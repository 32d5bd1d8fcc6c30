"""MAMLConfig: presets, overrides, validation errors."""
import pytest

from aedist_ros.learn.config import (ConfigError, ConfigTypeError, MAMLConfig,
                                     available_presets, field_names, load_preset,
                                     parse_overrides)

PRESETS = ["smoke", "point_goal", "ant_direction", "ant_velocity", "ant_goal",
           "tensegrity_incline"]


@pytest.mark.parametrize("name", PRESETS)
def test_presets_load_and_validate(name):
    cfg = load_preset(name)
    assert cfg.preset == name
    assert cfg.family in name or name in ("smoke",)
    assert MAMLConfig.from_dict(cfg.to_dict()) == cfg


def test_reference_settings():
    d = load_preset("ant_direction")
    assert (d.meta_batch_size, d.trajs_per_task, d.horizon) == (40, 40, 200)
    v = load_preset("ant_velocity")
    assert (v.meta_batch_size, v.trajs_per_task, v.horizon) == (40, 20, 200)
    t = load_preset("tensegrity_incline")
    assert t.horizon == 200
    for cfg in (d, v, t, load_preset("point_goal")):
        assert (cfg.fast_lr, cfg.max_kl, cfg.cg_iters, cfg.cg_damping) == (0.1, 0.01, 10, 1e-5)
        assert (cfg.ls_backtrack_ratio, cfg.ls_max_steps) == (0.8, 15)
        assert cfg.hidden_sizes == (100, 100) and cfg.init_std == 1.0
    assert set(PRESETS) <= set(available_presets())


def test_ant_presets_use_the_reference_action_convention():
    """Every Ant preset acts in N m (action_scale 150) at a 0.02 s step, as cbfinn/maml_rl."""
    from aedist_ros.sim.ant import REFERENCE_ACTION_SCALE
    for name in ("ant_direction", "ant_direction_mb10", "ant_velocity", "ant_goal"):
        cfg = load_preset(name)
        assert cfg.env_kwargs == {"action_scale": REFERENCE_ACTION_SCALE, "frame_skip": 2}
    small, ref = load_preset("ant_direction_mb10"), load_preset("ant_direction")
    assert small.meta_batch_size == 10
    diff = {k for k, v in small.to_dict().items() if ref.to_dict()[k] != v}
    assert diff <= {"meta_batch_size", "eval_num_tasks", "preset", "description"}


def test_defaults_and_every_field_documented():
    cfg = MAMLConfig()
    assert cfg.fast_lr == 0.1 and cfg.gamma == 0.99 and cfg.gae_lambda == 1.0
    import inspect

    from aedist_ros.learn import config as mod
    # the shared policy/TRPO part declares its fields, MAMLConfig the rest
    src = inspect.getsource(mod.MAMLConfig) + inspect.getsource(mod.PolicyTRPOSpec)
    for name in field_names():
        # each field declaration is followed by its docstring
        head = src.split(f"    {name}:", 1)[1]
        assert head.split("\n", 2)[1].strip().startswith('"""'), name


def test_overrides_and_parsing():
    ov = parse_overrides(["fast_lr=0.05", "hidden_sizes=[64, 64]", "first_order=true",
                          "env_kwargs.goal_tolerance=0.0", "description=hello world"])
    cfg = load_preset("smoke", ov)
    assert cfg.fast_lr == 0.05 and cfg.hidden_sizes == (64, 64) and cfg.first_order
    assert cfg.env_kwargs == {"goal_tolerance": 0.0} and cfg.description == "hello world"
    assert cfg.replace(seed=3).seed == 3
    with pytest.raises(ConfigError, match="key=value"):
        parse_overrides(["fast_lr"])


def test_load_preset_from_path(tmp_path):
    p = tmp_path / "mine.yaml"
    p.write_text("meta_batch_size: 3\nhorizon: 7\n")
    cfg = load_preset(str(p))
    assert cfg.meta_batch_size == 3 and cfg.preset == "mine"
    p.write_text("- a list\n")
    with pytest.raises(ConfigError, match="mapping"):
        load_preset(str(p))
    p.write_text("horizon: [1, 2\n")
    with pytest.raises(ConfigError, match="YAML"):
        load_preset(str(p))
    p.write_text("horizn: 7\n")
    with pytest.raises(ConfigError, match="unknown key"):
        load_preset(str(p))
    with pytest.raises(FileNotFoundError):
        load_preset(str(tmp_path / "missing.yaml"))


@pytest.mark.parametrize("changes, match", [
    ({"fast_lr": -0.1}, "fast_lr"),
    ({"meta_batch_size": 0}, "at least one task"),
    ({"family": "cheetah_dir"}, "unknown family"),
    ({"algo": "reptile"}, "unknown algo"),
    ({"activation": "gelu"}, "unknown activation"),
    ({"gamma": 1.5}, "gamma"),
    ({"max_kl": 0.0}, "max_kl"),
    ({"ls_backtrack_ratio": 1.0}, "ls_backtrack_ratio"),
    ({"num_inner_steps": 0}, "pretrain"),
    ({"hidden_sizes": [0, 4]}, "hidden_sizes"),
    ({"eval_step_sizes": []}, "eval_step_sizes"),
    ({"trajs_per_task": 0}, "trajs_per_task"),
    ({"hvp_method": "exact"}, "hvp_method"),
    ({"max_envs": 0}, "max_envs"),
])
def test_bad_values(changes, match):
    with pytest.raises(ConfigError, match=match):
        MAMLConfig(**changes)


@pytest.mark.parametrize("changes", [{"meta_batch_size": 2.5}, {"meta_batch_size": True},
                                     {"fast_lr": "0.1"}, {"first_order": 1},
                                     {"hidden_sizes": 100}, {"env_kwargs": [1]},
                                     {"family": 3}])
def test_wrong_types(changes):
    with pytest.raises(ConfigTypeError):
        MAMLConfig(**changes)


def test_unknown_keys_and_presets():
    with pytest.raises(ConfigError, match="unknown config key.*allowed"):
        MAMLConfig.from_dict({"fast_learning_rate": 0.1})
    with pytest.raises(ConfigError, match="unknown preset 'nope'; available"):
        load_preset("nope")
    with pytest.raises(ConfigError, match="unknown config key"):
        load_preset("smoke", {"bogus": 1})
    with pytest.raises(ConfigError, match="sub-keys"):
        load_preset("smoke", {"horizon.x": 1})
    with pytest.raises(ConfigTypeError):
        MAMLConfig.from_dict([("horizon", 3)])


def test_pretrain_allows_zero_inner_steps():
    assert MAMLConfig(algo="pretrain", num_inner_steps=0).num_inner_steps == 0
