"""The replay buffer: every sampled row is one whole transition; the ring; checkpoints."""

from __future__ import annotations

import numpy as np

from pursuit.training.buffer import ReplayBuffer

SHAPES = {"pursuer": (3, 5), "evader": (2, 4)}


def _transitions(ids: np.ndarray) -> tuple:
    """Transitions whose every number encodes its id (so a mixed-up row is visible)."""
    e = len(ids)

    def filled(*shape: int, off: float = 0.0) -> np.ndarray:
        return np.broadcast_to((ids + off).reshape(e, *([1] * len(shape))), (e, *shape)).astype(
            np.float32
        )

    obs = {t: filled(n, d) for t, (n, d) in SHAPES.items()}
    nxt = {t: filled(n, d, off=0.5) for t, (n, d) in SHAPES.items()}
    return obs, filled(5, 2, off=0.25), filled(5, off=0.75), nxt, ids % 3 == 0


def test_sampled_rows_are_whole_transitions() -> None:
    buf = ReplayBuffer(50, SHAPES, 5, seed=0)
    for start in range(0, 80, 16):  # wraps: the first 30 are overwritten
        buf.add(*_transitions(np.arange(start, start + 16)))
    assert len(buf) == 50
    s = buf.sample(400)
    ids = s["obs_pursuer"][:, 0, 0]
    assert set(ids.astype(int)) <= set(range(30, 80)) and len(set(ids)) > 30
    for k, off in (("obs_evader", 0), ("next_obs_pursuer", 0.5), ("act", 0.25), ("rew", 0.75)):
        v = s[k].reshape(400, -1)
        np.testing.assert_array_equal(v, np.broadcast_to((ids + off)[:, None], v.shape))
    np.testing.assert_array_equal(s["term"], ids.astype(int) % 3 == 0)
    obs = np.concatenate([s["obs_pursuer"].reshape(400, -1), s["obs_evader"].reshape(400, -1)], 1)
    np.testing.assert_array_equal(s["joint"], np.concatenate([obs, s["act"].reshape(400, -1)], 1))
    nxt = [s[f"next_obs_{t}"].reshape(400, -1) for t in SHAPES]
    np.testing.assert_array_equal(s["joint_next_obs"], np.concatenate(nxt, 1))
    assert s["next_obs_evader"].shape == (400, 2, 4) and s["term"].dtype == np.bool_


def test_state_dict_round_trip_samples_the_same() -> None:
    a = ReplayBuffer(40, SHAPES, 5, seed=3)
    a.add(*_transitions(np.arange(25)))
    b = ReplayBuffer(40, SHAPES, 5, seed=99)
    b.load_state_dict(a.state_dict())
    sa, sb = a.sample(64), b.sample(64)
    for k in sa:
        np.testing.assert_array_equal(sa[k], sb[k])
