"""The benchmark studies' runner (python -m action_transfer.benchmarks) on a
small study of Python environments, which needs no benchmark package; the
MiniGrid and MiniHack pieces where those packages are installed."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest

import action_transfer as at
from action_transfer import benchmarks
from action_transfer.benchmarks import _study
from conftest import expected_warnings


class Alternate(gym.Env):
    """Cells 0..n-1 from 0; in cell s, action s % 2 moves right and every
    other action stays; reaching the last cell terminates with reward 1.
    Action labels name the moves. ``layout`` shifts nothing: it is there
    to be a study's task."""

    def __init__(self, n=4, actions=5):
        self.n = n
        self.observation_space = gym.spaces.Discrete(n)
        self.action_space = gym.spaces.Discrete(actions)
        self.labels = [f"a{i}" for i in range(actions)]

    def get_action_meanings(self):
        return list(self.labels)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.s = 0
        return self.s, {}

    def step(self, action):
        if int(action) == self.s % 2:
            self.s += 1
        done = self.s == self.n - 1
        return self.s, (1.0 if done else 0.0), done, False, {"is_success": done}


def make(layout):
    return gym.wrappers.TimeLimit(Alternate(), 20)


def small_study(runs=2):
    aux = (_study.Task("Alternate", make, 300),)
    primary = (_study.Task("Alternate-big", make, 40, designers=("a0", "a1"), designers_source="the two moves",
                           state="the cell"),)
    return _study.Study(
        name="small", auxiliaries=aux, primaries=primary, runs=runs, checkpoint_every=10, eval_episodes=1,
        success=lambda r, t, tr, i: bool(t and r > 0), learner=dict(gamma=0.9, initial_q=1.0, alpha=0.5),
        auxiliary=dict(gamma=0.9, initial_q=1.0), readmit=dict(initial_q=0.0), auxiliary_layouts=(0, 1),
        notes=("a test study",))


def test_a_study_writes_its_results_and_resumes(tmp_path):
    out = str(tmp_path / "small")
    results = _study.run(small_study(), out, jobs=1)
    # Regular transfer keeps exactly the two moves, by name.
    assert results["transferred"]["T"]["actions"] == ["a0", "a1"]
    # The auxiliary steps of both runs (2 layouts x 300 episodes of at
    # least 3 steps, at most 20).
    assert 2 * 300 * 3 <= results["transferred"]["T"]["steps"] <= 2 * 300 * 20
    sets = results["primaries"]["Alternate-big"]["sets"]
    assert set(sets) == set(_study.SETS)
    for name, r in sets.items():
        assert r["runs"] == 2 and len(r["success"]) == len(r["episodes"]) == len(r["steps"])
        assert all(0.0 <= s <= 1.0 for s in r["success"])
    # Every set that holds both moves learns the task; F's 5 actions too.
    for name in ("F", "T", "R", "T+", "designers"):
        assert sets[name]["final_success"] == 1.0, name
    assert sets["T"]["size"] == 2 and sets["F"]["size"] is None
    # T, T+ and R explore in proportion to their transferred relevances.
    jobs = os.path.join(out, "jobs")
    for name, key in (("T", "T"), ("T+", "T"), ("R", "R")):
        (path,) = [p for p in os.listdir(jobs) if p.endswith(f"-{name}-0.json")]
        with open(os.path.join(jobs, path)) as f:
            assert json.load(f)["relevance"] == results["transferred"][key]["relevance"]
    files = sorted(os.listdir(out))
    assert {"REPORT.md", "results.json", "curves", "jobs"} <= set(files)
    report = open(os.path.join(out, "REPORT.md")).read()
    assert "| T (regular transfer) | 2 |" in report and "a0 (" in report
    with open(os.path.join(out, "curves", "Alternate-big-T.csv")) as f:
        assert f.readline().strip() == "episode,steps,success,success_se,return,return_se"
    # A rerun resumes: nothing is learned again, and the results are equal.
    stamps = {p: os.stat(os.path.join(out, "jobs", p)).st_mtime_ns for p in os.listdir(os.path.join(out, "jobs"))}
    again = _study.run(small_study(), out, jobs=1)
    assert again == json.loads(json.dumps(results))
    assert stamps == {p: os.stat(os.path.join(out, "jobs", p)).st_mtime_ns
                      for p in os.listdir(os.path.join(out, "jobs"))}


def test_another_configuration_does_not_resume_old_jobs(tmp_path):
    out = str(tmp_path / "small")
    _study.run(small_study(runs=2), out, jobs=1)
    before = set(os.listdir(os.path.join(out, "jobs")))
    results = _study.run(small_study(runs=3), out, jobs=1)
    assert results["primaries"]["Alternate-big"]["sets"]["F"]["runs"] == 3
    assert before < set(os.listdir(os.path.join(out, "jobs")))


def test_the_random_subset_is_drawn_per_run_and_reproducibly():
    study = small_study()
    transferred = {"T": {"actions": ["a0", "a1"]}}
    labels = [f"a{i}" for i in range(5)]
    draws = [_study._set_actions(study, study.primaries[0], "random", transferred, labels, r) for r in range(6)]
    assert all(len(d) == 2 for d in draws) and len({tuple(d) for d in draws}) > 1
    assert draws == [_study._set_actions(study, study.primaries[0], "random", transferred, labels, r)
                     for r in range(6)]


def test_designers_actions_missing_from_the_space_are_named():
    study = small_study()
    bad = _study.Task("x", make, 10, designers=("a0", "jump"))
    with pytest.raises(ValueError, match=r"x: the designers' actions \['jump'\] are not in its action space"):
        _study._set_actions(study, bad, "designers", {}, ["a0", "a1"], 0)


def test_an_unknown_benchmark_gets_one_line_listing_the_known_ones():
    proc = subprocess.run([sys.executable, "-m", "action_transfer.benchmarks", "nethack"], capture_output=True,
                          text=True)
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines() == [
        "python -m action_transfer.benchmarks: unknown study 'nethack'; the known ones are minigrid, minihack"]
    assert benchmarks.main(["minigrid", "--jobs", "0"]) == 2


def test_a_feature_hook_too_coarse_for_the_task_is_flagged():
    # Every observation to one feature: the greedy policy takes one action
    # everywhere, which cannot pass both kinds of cell.
    env = gym.wrappers.TimeLimit(Alternate(), 20)
    with expected_warnings("reached no terminal state in"):
        s = at.transfer(env, method="regular", episodes=300, seed=1, gamma=0.9, initial_q=1.0,
                        features=(lambda obs: [0], 1, 1))
    assert any("reached no terminal state" in w for w in s.diagnostics["warnings"])
    # The state itself: no such warning.
    fine = at.transfer(env, method="regular", episodes=300, seed=1, gamma=0.9, initial_q=1.0)
    assert fine.labels == ["a0", "a1"]


def test_minigrid_compact_state_tells_the_states_apart():
    pytest.importorskip("minigrid")
    from action_transfer.benchmarks import minigrid

    env = minigrid.CompactState(gym.make("MiniGrid-DoorKey-5x5-v0"), 3)
    first, _ = env.reset()
    assert env.reset(seed=99)[0] == first  # one layout, whatever the seed
    seen = {first}
    for action in (0, 0, 1, 2, 2, 3, 5):
        obs, *_ = env.step(action)
        assert env.observation_space.contains(obs)
        seen.add(obs)
    assert len(seen) > 3
    names = at.action_space_of(env)
    assert [label for label, _, _ in names.actions] == ["left", "right", "forward", "pickup", "drop", "toggle",
                                                        "done"]


def test_minihack_layouts_and_states():
    pytest.importorskip("minihack")
    from action_transfer.benchmarks import minihack

    make = minihack._maker("MiniHack-Room-Random-5x5-v0", minihack.SKILL_KEYS)
    env = make(4)
    a, _ = env.reset()
    b, _ = env.reset(seed=123)
    np.testing.assert_array_equal(a["blstats"], b["blstats"])  # the same layout every episode
    labels = [label for label, _, _ in at.action_space_of(env).actions]
    assert len(labels) == 121 and len(set(labels)) == 121
    assert set(minihack.COMPASS) <= set(labels)
    hook, n, k = minihack.SKILL_FEATURES
    rng = np.random.default_rng(0)
    for _ in range(60):
        obs, _, terminated, truncated, _ = env.step(int(rng.integers(121)))
        (i,) = hook(obs)
        assert 0 <= i < n
        if terminated or truncated:
            env.reset()
    env.close()
    assert set(minihack.restricted_actions("Freeze-Wand")) <= set(labels)


def test_the_results_do_not_depend_on_the_number_of_processes(tmp_path):
    one = _study.run(small_study(), str(tmp_path / "one"), jobs=1)
    two = _study.run(small_study(), str(tmp_path / "two"), jobs=2)

    def scores(results):
        return {p: {s: (r["success"], r["return"], r["steps"]) for s, r in e["sets"].items()}
                for p, e in results["primaries"].items()}

    assert scores(one) == scores(two)


def test_minigrid_auxiliary_failures_warn_and_successes_do_not():
    pytest.importorskip("minigrid")
    from action_transfer.benchmarks import minigrid

    kw = dict(method="regular", episodes=1000, seed=1, max_episode_steps=10_000)
    # At gamma 0.99 from Q = 0.01 the run on Empty-6x6 collapses (return
    # 0.92, then 0.04) and keeps all seven actions: each is named.
    env = minigrid.CompactState(gym.make("MiniGrid-Empty-6x6-v0"), 2)
    with expected_warnings("keeps 7 of 7 actions", "collapsed", "reached no terminal state"):
        failed = at.transfer(env, gamma=0.99, initial_q=0.01, **kw)
    assert len(failed) == 7
    # The study's auxiliary settings learn the navigation set, without a
    # warning (pytest turns any TransferWarning into an error).
    for name in ("Empty-5x5", "Empty-6x6"):
        s = at.transfer(minigrid.CompactState(gym.make(f"MiniGrid-{name}-v0"), 2), gamma=0.9, initial_q=0.0, **kw)
        assert s.labels == ["left", "right", "forward"]


def test_learn_runs_on_a_nethack_env_without_an_eval_env():
    pytest.importorskip("minihack")
    from action_transfer.benchmarks import minihack

    # NLE environments cannot be copied: learn scores on a fresh one made
    # from the spec.
    env = gym.make("MiniHack-Room-5x5-v0", observation_keys=("blstats",))
    curves = at.learn(env, episodes=4, runs=1, checkpoint_every=2, eval_episodes=1,
                      features=minihack.NAVIGATION_FEATURES, initial_q=0.01, success=minihack.success)
    assert curves.values.shape == curves.success.shape == (1, 3)
    env.close()


def test_a_job_learned_with_another_set_is_learned_again(tmp_path):
    out = str(tmp_path / "small")
    _study.run(small_study(), out, jobs=1)
    jobs = os.path.join(out, "jobs")
    (stale,) = [p for p in os.listdir(jobs) if p.endswith("-T-0.json")]
    with open(os.path.join(jobs, stale)) as f:
        job = json.load(f)
    job["actions"], job["success"] = ["a0"], [0.5] * len(job["success"])
    with open(os.path.join(jobs, stale), "w") as f:
        json.dump(job, f)
    again = _study.run(small_study(), out, jobs=1)
    assert again["primaries"]["Alternate-big"]["sets"]["T"]["final_success"] == 1.0
    with open(os.path.join(jobs, stale)) as f:
        assert json.load(f)["actions"] == ["a0", "a1"]
