"""The grid worlds as Gymnasium environments."""

from __future__ import annotations

import os
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import action_transfer as at

IDS = ["action_transfer/GridWorld-v0", "action_transfer/ContinuousGridWorld-v0"]


@pytest.mark.parametrize("env_id", IDS)
@pytest.mark.parametrize("render_mode", [None, "ansi", "rgb_array"])
def test_check_env_passes_without_warnings(env_id, render_mode):
    env = gym.make(env_id, map="primary", render_mode=render_mode)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped)


def test_actions_are_the_papers_164():
    env = gym.make(IDS[0], map="primary")
    assert env.action_space == gym.spaces.Discrete(164)
    actions = env.unwrapped.actions
    assert len(actions) == 164
    assert [a.direction for a in actions[::41]] == ["N", "S", "E", "W"]
    assert actions[0].p == 0.5 and actions[40].p == 0.9 and actions[40].label == "N0.90"
    assert all(a.index == i for i, a in enumerate(actions))
    # 149 empty cells, 5 quicksand, 1 goal on the primary map.
    assert env.observation_space == gym.spaces.Discrete(155)


def test_episodes_are_truncated_after_100_steps():
    for env_id in IDS:
        env = gym.make(env_id, map="primary")
        env.reset(seed=0)
        for t in range(1, 101):
            # W0.50 from anywhere: the discrete world never terminates.
            _, _, terminated, truncated, _ = env.step(123)
            if terminated:
                break
            assert truncated == (t == 100)


def test_reset_with_a_seed_is_reproducible():
    for env_id in IDS:
        env = gym.make(env_id, map="aux_b")
        runs = []
        for _ in range(2):
            obs, _ = env.reset(seed=42)
            steps = [env.step(a)[:2] for a in (0, 50, 100, 150)]
            runs.append((np.asarray(obs).tolist(), [(np.asarray(o).tolist(), r) for o, r in steps]))
        assert runs[0] == runs[1]


def test_reset_options_start_where_asked():
    env = gym.make(IDS[0], map="primary")
    assert env.reset(options={"state": 7})[0] == 7
    cont = gym.make(IDS[1], map="primary")
    obs, _ = cont.reset(options={"position": (0.5, 0.5)})
    assert obs.tolist() == [0.5, 0.5]
    with pytest.raises(ValueError, match="position"):
        cont.reset(options={"position": (-3.0, 0.5)})


def test_maps_by_name_path_and_text(repo):
    by_name = gym.make(IDS[0], map="aux_c").unwrapped
    by_path = gym.make(IDS[0], map=str(repo / "maps" / "aux_c.txt")).unwrapped
    text = (repo / "maps" / "aux_c.txt").read_text()
    by_text = gym.make(IDS[0], map=text).unwrapped
    assert by_name.core.name == by_path.core.name == "aux_c"
    assert by_name.observation_space == by_path.observation_space == by_text.observation_space
    small = gym.make(IDS[0], map="..\n.G\n").unwrapped
    assert small.observation_space == gym.spaces.Discrete(4)


def test_a_bad_map_is_a_value_error():
    with pytest.raises(ValueError, match="map"):
        gym.make(IDS[0], map="no_such_map")
    with pytest.raises(ValueError, match="map"):
        gym.make(IDS[0], map="..\n.X\n")


def test_map_files_are_read_as_atx_reads_them(tmp_path):
    # Not a regular file: refused without being opened, saying what it is.
    with pytest.raises(ValueError, match="a directory, not a regular file"):
        gym.make(IDS[0], map=str(tmp_path))
    if hasattr(os, "mkfifo"):
        fifo = tmp_path / "fifo"
        os.mkfifo(fifo)
        with pytest.raises(ValueError, match="a FIFO, not a regular file"):
            gym.make(IDS[0], map=str(fifo))
        link = tmp_path / "zero.txt"
        link.symlink_to("/dev/zero")
        with pytest.raises(ValueError, match="a device, not a regular file"):
            gym.make(IDS[0], map=str(link))
    # Over the size limit for tasks (4 GiB): refused before reading (a
    # sparse file, so it takes no space).
    huge = tmp_path / "huge.txt"
    with open(huge, "wb") as f:
        f.truncate((4 << 30) + 1)
    with pytest.raises(ValueError, match="over the limit of 4 GiB"):
        gym.make(IDS[0], map=str(huge))


def test_render_modes():
    env = gym.make(IDS[0], map="primary", render_mode="ansi")
    env.reset(seed=1)
    text = env.render()
    rows, cols = env.unwrapped.core.shape
    assert text.count("\n") == rows and text.count("A") == 1 and "G" in text
    assert all(len(line) == cols for line in text.splitlines())
    img = gym.make(IDS[1], map="primary", render_mode="rgb_array")
    img.reset(seed=1)
    frame = img.render()
    assert frame.shape == (rows * 16, cols * 16, 3) and frame.dtype == np.uint8
    # The agent is drawn in blue, once.
    assert ((frame == [40, 90, 220]).all(axis=2)).sum() > 0
