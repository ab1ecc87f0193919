"""Scenario config: every bad input is a ConfigError naming the key path, the value and
what is allowed; presets and TOML files; VecEnv's and the actions' own checks."""

from __future__ import annotations

import dataclasses
import math
import warnings

import numpy as np
import pytest

from pursuit.config import ConfigError, ScenarioConfig, TeamConfig, build, load_scenario
from pursuit.env.vector import MAX_ENVS, ActionError, VecEnv, make_vec_env

NAN, INF = float("nan"), float("inf")


def config_error(**overrides) -> ConfigError:
    with pytest.raises(ConfigError) as info:
        load_scenario("paper", **overrides)
    return info.value


# (overrides, key path, fragments the message must contain: the value and what is allowed)
BAD = [
    # unknown / misspelt keys, top level and nested, with the nearest valid key
    (dict(num_pursuer=3), "num_pursuer", ["unknown key", "'num_pursuers'"]),
    (dict(pursuer={"max_sped": 1.0}), "pursuer.max_sped", ["unknown key", "'max_speed'"]),
    (dict(evader={"atack_range": 1.0}), "evader.atack_range", ["'attack_range'"]),
    (
        dict(reward={"beta_1": -0.1}),
        "reward.beta_1",
        ["'beta1'", "valid keys: beta1, beta2, beta3"],
    ),
    (dict(zzz=1), "zzz", ["unknown key", "valid keys:"]),
    # wrong types
    (dict(num_pursuers="3"), "num_pursuers", ["expected an integer", "'3'"]),
    (dict(num_pursuers=2.5), "num_pursuers", ["expected an integer", "2.5"]),
    (dict(num_pursuers=True), "num_pursuers", ["expected an integer, got true"]),
    (dict(dt="fast"), "dt", ["expected a number", "'fast'"]),
    (dict(sensors_see_walls="yes"), "sensors_see_walls", ["expected true or false", "'yes'"]),
    (dict(pursuer=3), "pursuer", ["expected a table", "3"]),
    (dict(obstacle_radius=[1.0]), "obstacle_radius", ["expected 2 values", "[1.0]"]),
    (dict(obstacles=[[0.0, 0.0]]), "obstacles[0]", ["expected 3 values"]),
    (dict(obstacles=[[0, 0, 1], [1, 2, "x"]]), "obstacles[1][2]", ["expected a number", "'x'"]),
    (dict(initial_positions=[1, 2]), "initial_positions", ["expected a table"]),
    # NaN / inf
    (dict(dt=NAN), "dt", ["nan", "finite", "(0, 60]"]),
    (dict(arena_size=INF), "arena_size", ["inf", "finite", "(0, 10000]"]),
    (dict(evader={"max_accel": NAN}), "evader.max_accel", ["nan", "(0, inf)"]),
    (dict(reward={"beta2": INF}), "reward.beta2", ["inf", "finite"]),
    (dict(initial_positions={"pursuer_0": [NAN, 0.0]}), "initial_positions.pursuer_0[0]", ["nan"]),
    (dict(initial_headings={"evader_0": INF}), "initial_headings.evader_0", ["inf", "finite"]),
    # zero / negative sizes
    (dict(arena_size=-1.0), "arena_size", ["-1.0", "(0, 10000]"]),
    (dict(arena_size=0.0), "arena_size", ["0.0", "(0, 10000]"]),
    (dict(dt=0.0), "dt", ["0.0", "(0, 60]"]),
    (dict(dt=-1.0), "dt", ["-1.0", "(0, 60]"]),
    (dict(max_steps=0), "max_steps", ["0", "[1, 100000]"]),
    (dict(pursuer={"max_speed": 0.0}), "pursuer.max_speed", ["0.0", "(0, inf)"]),
    (dict(evader={"max_speed": -1.3}), "evader.max_speed", ["-1.3", "(0, inf)"]),
    (dict(pursuer={"max_accel": 0}), "pursuer.max_accel", ["0", "(0, inf)"]),
    (dict(pursuer={"detect_range": 0.0}), "pursuer.detect_range", ["(0, inf)"]),
    (dict(pursuer={"attack_range": 0.0}), "pursuer.attack_range", ["0.0", "(0, inf)"]),
    (dict(obstacle_radius=(0.0, 1.0)), "obstacle_radius[0]", ["0.0", "(0, inf)"]),
    (dict(obstacles=[[0.0, 0.0, -1.0]]), "obstacles[0].r", ["-1.0", "(0, inf)"]),
    (dict(dis_safe=-0.5), "dis_safe", ["-0.5", "[0, inf)"]),
    (dict(obs_noise_std=-0.1), "obs_noise_std", ["-0.1", "[0, inf)"]),
    (dict(obstacle_speed=-1.0), "obstacle_speed", ["[0, inf)"]),
    (dict(sensor_rays=0), "sensor_rays", ["0", "[1, 64]"]),
    (dict(sensor_fov_deg=400.0), "sensor_fov_deg", ["400.0", "[0, 360]"]),
    (dict(spawn_tries=0), "spawn_tries", ["0", "[1, 1000000]"]),
    (dict(spawn_margin=10.0), "spawn_margin", ["10.0", "[0, 10)"]),
    # team sizes
    (dict(num_pursuers=0), "num_pursuers", ["0", "[1, 64]"]),
    (dict(num_evaders=0), "num_evaders", ["0", "[1, 64]"]),
    (dict(num_evaders=65), "num_evaders", ["65", "[1, 64]"]),
    # relations between fields
    (dict(obstacle_radius=(1.3, 0.6)), "obstacle_radius", ["1.3", "0.6", "(min, max)"]),
    (
        dict(initial_positions={"pursuer_7": [0, 0]}),
        "initial_positions.pursuer_7",
        ["no such agent", "pursuer_0, pursuer_1, pursuer_2, evader_0"],
    ),
    (
        dict(initial_headings={"evader_1": 0.0}),
        "initial_headings.evader_1",
        ["no such agent", "'evader_0'"],
    ),
    (
        dict(initial_positions={"pursuer_0": [11.0, 0]}),
        "initial_positions.pursuer_0.x",
        ["11.0", "[-10, 10]"],
    ),
    (
        dict(initial_positions={"evader_0": [0, -10.5]}),
        "initial_positions.evader_0.y",
        ["-10.5", "[-10, 10]"],
    ),
    (
        dict(obstacles=[[12.0, 0.0, 1.0]]),
        "obstacles[0]",
        ["(12.0, 0.0)", "outside the arena", "[-10, 10]"],
    ),
    (dict(obstacles=[[0, 0, 1], [0, -10.1, 1]]), "obstacles[1]", ["outside the arena"]),
    (
        dict(num_obstacles=64, arena_size=5.0),
        "num_obstacles",
        ["64", "0.6", "cannot fit", "5.0 km"],
    ),
    (dict(num_obstacles=40, obstacle_radius=(2.0, 3.0)), "num_obstacles", ["40", "cannot fit"]),
]


@pytest.mark.parametrize(("overrides", "path", "fragments"), BAD, ids=[b[1] for b in BAD])
def test_bad_scenario_values_name_the_field_value_and_range(overrides, path, fragments):
    err = config_error(**overrides)
    assert err.path == path, str(err)
    assert str(err).startswith(f"{path}: ")
    for frag in fragments:
        assert frag in str(err), (frag, str(err))


def test_build_directly_and_nested_tables_report_the_full_path():
    with pytest.raises(ConfigError, match=r"^pursuer\.max_speed: .*\(0, inf\)"):
        build(ScenarioConfig, {"pursuer": {"max_speed": -2.0}})
    with pytest.raises(ConfigError, match=r"^max_sped: unknown key; did you mean 'max_speed'"):
        build(TeamConfig, {"max_sped": 1.0})


def test_config_is_frozen():
    cfg = load_scenario("paper")
    with pytest.raises(dataclasses.FrozenInstanceError):
        cfg.dt = 2.0  # type: ignore[misc]


def test_paper_preset_equals_the_spec_defaults():
    cfg = load_scenario("paper")
    assert cfg == ScenarioConfig()  # the preset documents the defaults, nothing more
    assert (cfg.num_pursuers, cfg.num_evaders, cfg.num_obstacles) == (3, 1, 2)
    assert (cfg.arena_size, cfg.half, cfg.dt, cfg.max_steps) == (20.0, 10.0, 1.0, 50)
    assert cfg.obstacle_radius == (0.6, 1.3) and cfg.obstacles is None
    assert cfg.pursuer == TeamConfig(
        max_speed=1.0, max_accel=0.3, detect_range=1.5, attack_range=1.2
    )
    ev = cfg.evader
    assert (ev.max_speed, ev.max_accel, ev.detect_range) == (1.3, 0.4, 1.5)
    assert (cfg.reward.beta1, cfg.reward.beta2, cfg.reward.beta3) == (-0.1, 10.0, 1.0)
    assert (cfg.dis_safe, cfg.sensor_rays, cfg.sensor_fov_deg) == (0.5, 5, 90.0)
    assert not (cfg.sensors_see_walls or cfg.terminate_on_capture or cfg.terminate_on_collision)
    assert cfg.obstacle_speed == 0.0 and cfg.obs_noise_std == 0.0 and cfg.action_noise_std == 0.0
    assert cfg.pursuer_obs_dim == 15 and cfg.evader_obs_dim == 15  # the paper's actor input
    assert cfg.agent_names == ("pursuer_0", "pursuer_1", "pursuer_2", "evader_0")
    env = make_vec_env("paper", num_envs=2)
    obs = env.reset()
    assert obs["pursuer"].shape == (2, 3, 15) and obs["evader"].shape == (2, 1, 15)


def test_exp3_preset_is_table_5():
    cfg = load_scenario("exp3")
    assert cfg.obstacles == ((6.0, 7.0, 1.0), (3.0, 4.0, 1.0))
    assert dict(cfg.initial_positions) == {
        "pursuer_0": (-7.3, 7.7),
        "pursuer_1": (4.2, 4.0),
        "pursuer_2": (-8.0, -2.9),
        "evader_0": (2.0, 8.0),
    }
    assert dict(cfg.initial_headings) == dict.fromkeys(cfg.agent_names, 0.0)
    assert cfg.n_obstacles == 2


def test_overrides_apply_on_top_of_a_preset():
    cfg = load_scenario("exp3", max_steps=80, pursuer={"max_speed": 0.9})
    assert cfg.max_steps == 80 and cfg.pursuer.max_speed == 0.9
    assert cfg.pursuer.max_accel == 0.3 and cfg.obstacles == ((6.0, 7.0, 1.0), (3.0, 4.0, 1.0))
    assert load_scenario(cfg, dt=0.5).dt == 0.5 and cfg.dt == 1.0  # a copy, not a mutation
    assert load_scenario({"num_evaders": 2}).num_evaders == 2


@pytest.mark.parametrize(("name", "hint"), [("papr", "'paper'"), ("exp4", "'exp3'"), ("nope", "")])
def test_unknown_preset_names_the_presets_and_suggests_one(name, hint):
    with pytest.raises(ConfigError) as info:
        load_scenario(name)
    msg = str(info.value)
    assert f"unknown preset {name!r}" in msg and "chase1v1, exp3, paper" in msg
    assert (f"did you mean {hint}" in msg) == bool(hint)


def test_toml_file_loads_with_or_without_a_scenario_table(tmp_path):
    f = tmp_path / "mine.toml"
    f.write_text("[scenario]\nnum_pursuers = 2\n\n[scenario.pursuer]\nmax_speed = 0.8\n")
    cfg = load_scenario(f)
    assert cfg.num_pursuers == 2 and cfg.pursuer.max_speed == 0.8 and cfg.pursuer.max_accel == 0.3
    assert load_scenario(str(f)) == cfg
    top = tmp_path / "top.toml"
    top.write_text("num_evaders = 2\nobstacles = [[1.0, 2.0, 0.5]]\n")
    assert load_scenario(top).num_evaders == 2
    assert load_scenario(top, num_evaders=3).num_evaders == 3


def test_toml_syntax_error_names_the_file_and_line(tmp_path):
    f = tmp_path / "broken.toml"
    f.write_text("[scenario]\nnum_pursuers = = 3\n")
    with pytest.raises(ConfigError) as info:
        load_scenario(f)
    assert (
        str(f) in str(info.value)
        and "invalid TOML" in str(info.value)
        and "line 2" in str(info.value)
    )


def test_toml_file_errors_name_the_key_path(tmp_path):
    f = tmp_path / "typo.toml"
    f.write_text("[scenario.pursuer]\nmax_sped = 0.8\n")
    with pytest.raises(
        ConfigError, match=r"^pursuer\.max_sped: unknown key; did you mean 'max_speed'"
    ):
        load_scenario(f)
    g = tmp_path / "range.toml"
    g.write_text("[scenario]\ndt = -1.0\n")
    with pytest.raises(ConfigError, match=r"^dt: -1.0 is out of range; allowed \(0, 60\]"):
        load_scenario(g)


def test_a_scenario_file_needs_no_toml_suffix(tmp_path):
    """A path is a file whatever its name: bash's ``--scenario <(…)`` is ``/dev/fd/63``."""
    import os
    import threading

    plain = tmp_path / "scenario"
    plain.write_text("obstacle_speed = 0.05\n")
    assert load_scenario(str(plain)).obstacle_speed == 0.05
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    writer = threading.Thread(target=lambda: fifo.write_text("obstacle_speed = 0.07\n"))
    writer.start()
    assert load_scenario(str(fifo)).obstacle_speed == 0.07
    writer.join()
    with pytest.raises(ConfigError, match="'configs/nothere' does not exist"):
        load_scenario("configs/nothere")
    with pytest.raises(ConfigError, match="unknown preset 'papr'"):
        load_scenario("papr")  # a bare name is still a preset


def test_missing_toml_file(tmp_path):
    with pytest.raises(ConfigError, match="does not exist"):
        load_scenario(tmp_path / "missing.toml")


# --------------------------------------------------------------------------- VecEnv
@pytest.mark.parametrize("seed", [-1, 2**63, 1.5, "7", True, np.float64(2.0)])
def test_vec_env_rejects_what_is_not_a_seed(seed):
    """A float is not truncated, a string not parsed, a negative seed not left to NumPy."""
    with pytest.raises(ValueError, match=r"^seed: .* is not an integer in \[0, "):
        VecEnv(load_scenario("paper"), num_envs=2, seed=seed)
    env = VecEnv(load_scenario("paper"), num_envs=2)
    with pytest.raises(ValueError, match=r"^seed: "):
        env.reset(seed=seed)


def test_vec_env_seeds_are_python_or_numpy_integers_and_none_is_zero():
    obs = [
        VecEnv(load_scenario("paper"), num_envs=3, seed=s).reset()["pursuer"]
        for s in (3, np.int64(3), None, 0)
    ]
    np.testing.assert_array_equal(obs[0], obs[1])
    np.testing.assert_array_equal(obs[2], obs[3])  # documented: None is seed 0
    assert not np.array_equal(obs[0], obs[2])


@pytest.mark.parametrize("num_envs", [0, -3, MAX_ENVS + 1, 2.5, True, "4", None])
def test_vec_env_rejects_bad_num_envs(num_envs):
    with pytest.raises(ValueError, match=r"^num_envs: ") as info:
        VecEnv(load_scenario("paper"), num_envs=num_envs)
    assert repr(num_envs) in str(info.value) or str(num_envs) in str(info.value)


def test_vec_env_accepts_numpy_integers_and_refuses_step_before_reset():
    env = VecEnv(load_scenario("paper"), num_envs=np.int64(3))
    assert env.num_envs == 3
    with pytest.raises(RuntimeError, match="before reset"):
        env.step(np.zeros((3, 4, 2)))


@pytest.fixture(scope="module")
def env4():
    env = make_vec_env("paper", num_envs=4, seed=0)
    env.reset()
    return env


@pytest.mark.parametrize("shape", [(4, 4), (4, 3, 2), (3, 4, 2), (4, 4, 3), (4, 4, 2, 1)])
def test_actions_of_the_wrong_shape(env4, shape):
    with pytest.raises(ActionError) as info:
        env4.step(np.zeros(shape))
    msg = str(info.value)
    assert str(shape) in msg and "(4, 4, 2)" in msg and "pursuer_0" in msg


@pytest.mark.parametrize(
    ("value", "env", "agent"),
    [
        ([NAN, 0.0], 2, 3),
        ([0.0, INF], 0, 1),
        ([1.5, 0.0], 3, 0),
        ([0.0, -1.01], 1, 2),
    ],
)
def test_bad_action_values_name_the_env_and_agent(env4, value, env, agent):
    a = np.zeros((4, 4, 2))
    a[env, agent] = value
    before = env4.state
    with pytest.raises(ActionError) as info:
        env4.step(a)
    msg = str(info.value)
    assert f"env {env}" in msg and env4.agent_names[agent] in msg and "[-1, 1]" in msg
    shown = [str(v) for v in value if not math.isfinite(v) or abs(v) > 1]
    assert all(s in msg for s in shown), msg
    assert env4.state is before  # nothing was stepped


@pytest.mark.parametrize(
    ("actions", "given"),
    [
        ("abc", "'abc'"),
        (None, "None"),
        (np.zeros((4, 4, 2), dtype=complex), "ndarray of complex128, shape (4, 4, 2)"),
        ([[0.0, 0.0], [0.0]], "[[0.0, 0.0], [0.0]]"),  # ragged
        (np.full((4, 4, 2), "x"), "ndarray of <U1, shape (4, 4, 2)"),
        (np.zeros((4, 4, 2), dtype=object), "ndarray of object, shape (4, 4, 2)"),
    ],
)
def test_actions_that_are_not_real_numbers(env4, actions, given):
    """Text, complex numbers (once cut to their real part with a ComplexWarning), ragged
    lists and objects: an ActionError naming ``actions``, what was given and what is
    expected, never NumPy's TypeError/ValueError; nothing is stepped."""
    before = env4.state
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no ComplexWarning on the way
        with pytest.raises(ActionError) as info:
            env4.step(actions)
    msg = str(info.value)
    assert msg.startswith(f"actions: {given} is not an array of real numbers; "), msg
    assert "float array of shape (4, 4, 2)" in msg and "[-1, 1]" in msg and "\n" not in msg
    assert env4.state is before


def test_actions_keyed_by_team_say_how_to_join_them(env4):
    """Observations come keyed by team; actions so keyed are a plausible slip: the error says
    how to build the one (E, N, 2) array (pursuers first)."""
    per_team = {"pursuer": np.zeros((4, 3, 2)), "evader": np.zeros((4, 1, 2))}
    with pytest.raises(ActionError) as info:
        env4.step(per_team)
    msg = str(info.value)
    assert msg.startswith("actions: a dict with keys 'pursuer', 'evader'; expected one float")
    assert "(4, 4, 2)" in msg and "not one array per team" in msg
    assert "np.concatenate([actions['pursuer'], actions['evader']], axis=1)" in msg
    env4.step(np.concatenate([per_team["pursuer"], per_team["evader"]], axis=1))  # as said


def test_integer_bool_and_list_actions_are_still_accepted(env4):
    env4.step(np.zeros((4, 4, 2), dtype=np.int8))
    env4.step(np.zeros((4, 4, 2), dtype=bool))
    env4.step([[[0, 0]] * 4] * 4)


def test_actions_on_the_boundary_are_accepted(env4):
    a = np.full((4, 4, 2), -1.0)
    a[0, 0] = [1.0 + 1e-9, -1.0 - 1e-9]  # float rounding of a tanh output
    env4.step(a.astype(np.float32))
    env4.step(a)


# --------------------------------------------------------------------------- NumPy scalars
def test_numpy_scalars_count_as_numbers_and_are_stored_plain():
    from pursuit.config.run import load_run
    from pursuit.training.runs import config_toml

    env = make_vec_env("paper", num_obstacles=np.int64(3), arena_size=np.float32(30.0))
    assert env.config.num_obstacles == 3 and type(env.config.num_obstacles) is int
    assert env.config.arena_size == 30.0 and type(env.config.arena_size) is float
    run = load_run("smoke", overrides={"train": {"seed": np.int64(3)}})
    assert type(run.train.seed) is int
    assert run == load_run("smoke", overrides={"train": {"seed": 3}})
    lr = load_run("smoke", overrides={"learner": {"actor_lr": np.float32(0.5)}})
    assert type(lr.learner.actor_lr) is float and lr.learner.actor_lr == 0.5
    assert "seed = 3\n" in config_toml(run) and "actor_lr = 0.5\n" in config_toml(lr)


@pytest.mark.parametrize("flag", [True, np.bool_(True)])
@pytest.mark.parametrize(
    ("key", "says"), [("num_obstacles", "expected an integer"), ("dt", "expected a number")]
)
def test_bools_are_still_not_numbers(flag, key, says):
    with pytest.raises(ConfigError, match=f"^{key}: {says}"):
        load_scenario("paper", **{key: flag})


def test_integer_bounds_print_exactly():
    from pursuit.config.run import load_run

    with pytest.raises(ConfigError) as info:
        load_run("smoke", overrides={"train": {"seed": -1}})
    assert str(info.value) == "train.seed: -1 is out of range; allowed [0, 9223372036854775807]"
    with pytest.raises(ConfigError, match=r"allowed \[1, 1000000000\]$"):
        load_run("smoke", overrides={"train": {"episodes": 0}})
    with pytest.raises(ConfigError, match=r"allowed \(0, 10000\]$"):  # a float field: as ever
        load_scenario("paper", arena_size=0.0)


def test_a_bare_run_section_key_points_at_its_section() -> None:
    """``--set gamma=0.9`` meant ``learner.gamma``: train suggests it, the commands that
    play existing players say it is a training setting."""
    from pursuit.config.overrides import normalize_overrides

    with pytest.raises(ConfigError, match=r"^gamma: unknown key; did you mean 'learner.gamma'"):
        normalize_overrides({"gamma": 0.9}, run=True)
    with pytest.raises(ConfigError, match=r"^batch_size: .*did you mean 'train.batch_size'"):
        normalize_overrides({"batch_size": 8}, run=True)
    with pytest.raises(ConfigError, match=r"^gamma: a training setting \(learner.gamma\)"):
        normalize_overrides({"gamma": 0.9}, run=False)
    with pytest.raises(ConfigError, match=r"did you mean 'num_obstacles'"):  # near names still
        normalize_overrides({"num_obstacels": 3}, run=True)
