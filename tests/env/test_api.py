"""The native VecEnv API used the Gymnasium way fails loudly and says what to write; the
results have short reprs; help() documents every field and the observation layout; the
first use of uncompiled kernels says so once."""

from __future__ import annotations

import pydoc
import subprocess
import sys

import numpy as np
import pytest

import pursuit
from pursuit.env.core import StepOut, TeamObs


@pytest.fixture(scope="module")
def env() -> pursuit.VecEnv:
    return pursuit.make_vec_env("paper", num_envs=4, seed=0)


def test_gymnasium_style_reset_unpacking_raises(env: pursuit.VecEnv) -> None:
    with pytest.raises(TypeError, match=r"write `obs = env\.reset\(\)`.*obs\.items\(\)"):
        _obs, _info = env.reset(seed=0)


def test_gymnasium_style_step_unpacking_raises(env: pursuit.VecEnv) -> None:
    env.reset(seed=0)
    a = np.zeros((4, env.num_agents, 2))
    with pytest.raises(TypeError, match=r"not Gymnasium's .* `out = env\.step\(actions\)`"):
        _obs, _reward, _terminated, _truncated, _info = env.step(a)
    with pytest.raises(TypeError, match="read its fields"):
        env.step(a)[0]


def test_the_observation_mapping_still_works_as_a_mapping(env: pursuit.VecEnv) -> None:
    obs = env.reset(seed=0)
    assert isinstance(obs, TeamObs) and isinstance(obs, dict)
    assert list(obs.keys()) == ["pursuer", "evader"] and "pursuer" in obs and len(obs) == 2
    assert obs["pursuer"].shape == (4, 3, 15) and obs["evader"].shape == (4, 1, 15)
    assert type(dict(obs)) is dict and list(dict(obs)) == ["pursuer", "evader"]
    assert {**obs}.keys() == obs.keys()
    out = env.step(np.zeros((4, env.num_agents, 2)))
    assert isinstance(out.obs, TeamObs) and isinstance(out.next_obs, TeamObs)


def test_reprs_list_fields_with_shapes_and_dtypes(env: pursuit.VecEnv) -> None:
    obs = env.reset(seed=0)
    assert repr(obs) == "TeamObs(pursuer=float32(4, 3, 15), evader=float32(4, 1, 15))"
    text = repr(env.step(np.zeros((4, env.num_agents, 2))))
    for line in (
        "reward=float32(4, 4)",
        "terminated=bool(4,)",
        "caught_by=int64(4, 1)",
        "obs={'pursuer': float32(4, 3, 15)",
        "episode={'return': float64(4, 4)",
    ):
        assert line in text, text
    assert len(text) < 1000


def test_step_out_keeps_replace_and_done(env: pursuit.VecEnv) -> None:
    env.reset(seed=0)
    out = env.step(np.zeros((4, env.num_agents, 2)))
    ones = np.ones(4, bool)
    assert out._replace(truncated=ones).done.all() and not out.done.any()


def test_help_documents_every_field_and_the_observation_layout() -> None:
    text = pydoc.render_doc(pursuit.make_vec_env, renderer=pydoc.plaintext)
    text += pydoc.render_doc(pursuit.VecEnv, renderer=pydoc.plaintext)
    for part in ("[v_x, v_y, x, y]", "teammates' positions", "opponent", "5 range readings"):
        assert part in text, part
    doc = StepOut.__doc__ or ""
    for field in StepOut.__dataclass_fields__:
        assert f"``{field}``" in doc, field
    assert "docs/spec.md" in text and "SPEC §" not in text


def test_an_empty_kernel_cache_is_announced_once(tmp_path, monkeypatch, capsys) -> None:
    import pursuit.env as penv

    pursuit.make_vec_env().reset()  # compiled and cached by now
    note = "pursuit: compiling the environment kernels once"
    for cache, said in ((penv.CACHE_DIR, False), (str(tmp_path), True)):
        monkeypatch.setattr(penv, "CACHE_DIR", cache)
        monkeypatch.setattr(penv, "_announced", False)
        penv.announce_compile()
        penv.announce_compile()
        assert capsys.readouterr().err.count(note) == int(said), cache


@pytest.mark.slow
def test_the_first_use_of_uncompiled_kernels_says_so_once(tmp_path) -> None:
    """An empty numba cache (a fresh install): one line on stderr; a warm one: silence."""
    code = (
        "import numpy as np, pursuit; e = pursuit.make_vec_env(); e.reset(); e.reset(); "
        "e.step(np.zeros((1, 4, 2))); pursuit.make_vec_env().reset()"
    )
    env = {"PURSUIT_NUMBA_CACHE": str(tmp_path), "PATH": "/usr/bin:/bin"}
    runs = [
        subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
        for _ in range(2)
    ]
    assert all(r.returncode == 0 for r in runs), runs[0].stderr
    note = "pursuit: compiling the environment kernels once"
    assert runs[0].stderr.count(note) == 1, runs[0].stderr
    assert note not in runs[1].stderr  # the cache is warm now


@pytest.mark.parametrize(
    ("config", "hint"),
    [("paper", "make_vec_env('paper', num_envs=...)"), ({"max_steps": 3}, "load_scenario(")],
    ids=["preset-name", "mapping"],
)
def test_vecenv_refuses_what_is_no_scenario_config_pointing_to_make_vec_env(
    config, hint: str
) -> None:
    with pytest.raises(pursuit.ConfigError) as info:
        pursuit.VecEnv(config)  # type: ignore[arg-type]
    text = str(info.value)
    assert text.startswith(f"config: {config!r} ({type(config).__name__}) is not a ScenarioConfig")
    assert hint in text


def test_the_package_lists_its_public_names_not_its_typing_helpers() -> None:
    names = dir(pursuit)
    assert set(pursuit.__all__) <= set(names)  # the lazy ones (evaluate, load_policy) too
    assert {"env", "policies", "experiments"} <= set(names)
    assert not {"Any", "TYPE_CHECKING", "annotations", "_LAZY"} & set(names)
    for name in pursuit.__all__:
        assert getattr(pursuit, name) is not None
