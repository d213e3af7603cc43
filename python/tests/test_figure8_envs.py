"""``figure8(output, primary=env, auxiliary={...})``: the Figure 8 protocol on
Gymnasium environments, through the same runner, results directory and
report as the grid world's."""

from __future__ import annotations

import json
import subprocess

import gymnasium as gym
import pytest

import action_transfer as at

from test_callback import Corridor


class Mirrored(Corridor):
    """The corridor walked the other way: start at the right end, +1 at the
    left end, so the move it needs is 0 (left), not 2."""

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.s = self.n - 1
        return self.s, {}

    def step(self, action):
        self.s = max(0, min(self.n - 1, self.s + {0: -1, 1: 0, 2: 1}.get(int(action), 0)))
        done = self.s == 0
        return self.s, (1.0 if done else -0.1), done, False, {}


class Raising(Corridor):
    """A corridor whose 500th step raises."""

    steps = 0

    def step(self, action):
        Raising.steps += 1
        if Raising.steps == 500:
            raise RuntimeError("the simulator broke")
        return super().step(action)


def corridor(cls=Corridor):
    return gym.wrappers.TimeLimit(cls(), 50)


SMALL = {
    "runs": 2,
    "learner.episodes": 200,
    "learner.initial_q": 1.0,
    "checkpoint_every": 50,
    "auxiliary_solver.learner.episodes": 2000,
    "auxiliary_solver.learner.initial_q": 1.0,
    "gymnasium.own_episodes": 2000,
    "gymnasium.gamma": 0.9,
    "gymnasium.eval_episodes": 2,
}


def run(out, auxiliary=None, **overrides):
    auxiliary = auxiliary if auxiliary is not None else {"same": corridor(), "mirrored": corridor(Mirrored)}
    return at.figure8(out, primary=corridor(), auxiliary=auxiliary, overrides={**SMALL, **overrides})


def final(summary_dir, curve):
    rows = (summary_dir / "curves" / f"{curve}.csv").read_text().splitlines()
    header, last = rows[0].split(","), rows[-1].split(",")
    return float(last[header.index("mean")])


def test_the_protocol_runs_on_environments(tmp_path):
    out = tmp_path / "corridor"
    summary = run(out)
    assert [p["map"] for p in summary["panels"]] == ["same", "mirrored"]
    assert "optimum" not in summary
    sets = {p.stem: [a["index"] for a in json.loads(p.read_text())["actions"]] for p in (out / "sets").glob("*.json")}
    assert set(sets) == {"F", "O", "T-same", "R-same", "X-same", "T-mirrored", "R-mirrored", "X-mirrored"}
    # The auxiliary task's greedy moves: right on the same corridor, left on
    # the mirrored one; O is learned on the primary itself.
    assert 2 in sets["T-same"] and 2 in sets["O"]
    assert 2 not in sets["T-mirrored"] and 0 in sets["T-mirrored"]
    assert len(sets["R-mirrored"]) >= len(sets["T-mirrored"])
    assert len(sets["X-mirrored"]) == len(sets["R-mirrored"])
    # With the right move the greedy policy walks right: 4 steps of -0.1 and
    # +1; without it the end is never reached, 50 steps of -0.1.
    assert final(out, "T-same") == pytest.approx(0.6)
    assert final(out, "F") == pytest.approx(0.6)
    assert final(out, "T-mirrored") == pytest.approx(-5.0)
    report = (out / "REPORT.md").read_text()
    assert report.startswith("# Figure 8 on Gymnasium environments")
    assert "The paper's claims" not in report
    # The environments' descriptions.
    assert "class: test_callback.Corridor" in report and "class: test_figure8_envs.Mirrored" in report
    assert (out / "figure8.png").stat().st_size > 0


def test_the_same_call_gives_the_same_files_and_continues_a_directory(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    first = run(a, auxiliary=[corridor(Mirrored)])
    run(b, auxiliary=[corridor(Mirrored)])
    for sub in ("curves", "sets", "runs"):
        names = sorted(str(p.relative_to(a)) for p in (a / sub).rglob("*.*"))
        assert names and names == sorted(str(p.relative_to(b)) for p in (b / sub).rglob("*.*"))
        for name in names:
            assert (a / name).read_bytes() == (b / name).read_bytes(), name
    # A lost run is recomputed, identical; the rest is kept.
    lost = a / "runs" / "T-aux_1" / "0001.csv"
    kept = lost.read_bytes()
    lost.unlink()
    assert run(a, auxiliary=[corridor(Mirrored)]) == first
    assert lost.read_bytes() == kept


def test_a_directory_continues_only_with_the_same_environments(tmp_path):
    out = tmp_path / "corridor"
    run(out, auxiliary={"other": corridor()}, runs=1)
    changed = corridor()
    changed.unwrapped.n = 7
    with pytest.raises(ValueError, match="holds results for a different other"):
        run(out, auxiliary={"other": changed}, runs=1)
    with pytest.raises(ValueError, match="holds results of another configuration"):
        run(out, auxiliary={"other": corridor()}, runs=2)


def test_the_command_line_refuses_the_directory_and_says_how_to_continue_it(tmp_path, atx):
    out = tmp_path / "corridor"
    run(out, auxiliary={"other": corridor()}, runs=1)
    done = subprocess.run([str(atx), "-q", "figure8", "--resume", str(out)], capture_output=True, text=True)
    assert done.returncode != 0
    assert "Python environments" in done.stderr and "action_transfer.figure8" in done.stderr
    assert len(done.stderr.strip().splitlines()) == 1


def test_an_exception_of_an_environment_propagates_and_the_directory_is_kept(tmp_path):
    out = tmp_path / "corridor"
    Raising.steps = 0
    with pytest.raises(RuntimeError, match="the simulator broke"):
        run(out, auxiliary={"broken": corridor(Raising)})
    assert (out / "config.toml").exists()


@pytest.mark.parametrize("kwargs, message", [
    ({"overrides": {"gymnasium.gamma": 1.0}}, r"gymnasium.gamma must be in \[0, 1\), found 1"),
    ({"overrides": {"gymnasium.eval_episodes": 0}}, r"gymnasium.eval_episodes must be at least 1"),
    ({"overrides": {"gymnasium.tiles_per_dim": []}}, r"gymnasium.tiles_per_dim"),
    ({"overrides": {"gymnasium.bogus": 1}}, r"gymnasium.bogus"),
    ({"overrides": {"rtp.value_range": "model"}}, r'rtp.value_range must be "observed"'),
    ({"overrides": {"auxiliary_solver.solver": "exact"}}, r'auxiliary_solver.solver must be "q-learning"'),
    ({"overrides": {"readmit": True}}, r"readmit.initial_q: a Python environment has no reward model"),
    ({"overrides": {"rtp.phi": 2}}, r"rtp.phi"),
    ({"auxiliary": {"a b": None}}, r"auxiliary\['a b'\]: expected a gymnasium.Env"),
    ({"auxiliary": {"a/b": "env"}}, r"expected a gymnasium.Env"),
    ({"auxiliary": {}}, r"^auxiliary: give at least one"),
    ({"auxiliary": "corridor"}, r"^auxiliary: expected a dict"),
    ({"primary": None}, r"^primary: give both"),
    ({"continuous": True}, r"^continuous: the grid-world variants take no environments"),
])
def test_bad_input_is_one_error_naming_it(tmp_path, kwargs, message):
    args = {"primary": corridor(), "auxiliary": {"a": corridor()}, **kwargs}
    out = tmp_path / "x"
    with pytest.raises(ValueError, match=message) as e:
        at.figure8(out, **args)
    assert "\n" not in str(e.value)
    assert not out.exists()


def test_names_and_spaces_are_checked(tmp_path):
    out = tmp_path / "x"
    with pytest.raises(ValueError, match=r'task name "a b": a Python environment\'s name must be'):
        at.figure8(out, primary=corridor(), auxiliary={"a b": corridor()})
    wide = gym.wrappers.TimeLimit(Corridor(actions=9), 50)
    with pytest.raises(ValueError, match=r"^auxiliary\['wide'\]: its actions differ from the primary's: 9 actions against \d+; every"):
        at.figure8(out, primary=corridor(), auxiliary={"wide": wide})
    longer = gym.wrappers.TimeLimit(Corridor(n=7), 50)
    with pytest.raises(ValueError, match=r"^auxiliary\['long'\]: its observation space Discrete\(7\)"):
        at.figure8(out, primary=corridor(), auxiliary={"long": longer})
    assert not out.exists()


def test_box_observations_are_tile_coded_within_the_given_bounds(tmp_path):
    def cart(length):
        env = gym.make("CartPole-v1")
        env.unwrapped.length = length
        return env

    bounds = [[-4.8, 4.8], [-3.0, 3.0], [-0.42, 0.42], [-3.5, 3.5]]
    with pytest.raises(ValueError, match=r"^gymnasium.bounds: the primary's observation space Box"):
        at.figure8(tmp_path / "x", primary=cart(0.5), auxiliary={"long": cart(1.0)})
    with pytest.raises(ValueError, match=r"^gymnasium.bounds: 3 pairs for an observation of 4 numbers"):
        at.figure8(tmp_path / "x", primary=cart(0.5), auxiliary={"long": cart(1.0)},
                   overrides={"gymnasium.bounds": bounds[:3]})
    assert not (tmp_path / "x").exists()
    out = tmp_path / "cartpole"
    summary = at.figure8(out, primary=cart(0.5), auxiliary={"long": cart(1.0)}, quick=True,
                         overrides={"gymnasium.bounds": bounds})
    assert [p["map"] for p in summary["panels"]] == ["long"]
    assert "length: 1.0" in (out / "maps" / "long.txt").read_text()
    assert "bounds = [[-4.8, 4.8]" in (out / "config.toml").read_text()
    # bounds=(low, high), transfer's convention, is the same configuration:
    # the same call continues the finished directory instead of refusing it.
    low, high = [p[0] for p in bounds], [p[1] for p in bounds]
    again = at.figure8(out, primary=cart(0.5), auxiliary={"long": cart(1.0)}, quick=True, bounds=(low, high))
    assert again == summary
    with pytest.raises(ValueError, match=r"^bounds: give bounds=\(low, high\) or overrides\['gymnasium.bounds'\]"):
        at.figure8(out, primary=cart(0.5), auxiliary={"long": cart(1.0)}, quick=True, bounds=(low, high),
                   overrides={"gymnasium.bounds": bounds})
    with pytest.raises(ValueError, match=r"^bounds: expected \(low, high\), each a number or an array of shape"):
        at.figure8(tmp_path / "y", primary=cart(0.5), auxiliary={"long": cart(1.0)}, bounds=(low[:3], high))
    with pytest.raises(ValueError, match=r"^bounds: only figure8 on environments"):
        at.figure8(tmp_path / "y", quick=True, bounds=(low, high))
    assert not (tmp_path / "y").exists()


def test_the_study_script_runs(tmp_path, repo):
    import sys

    out = tmp_path / "cartpole"
    done = subprocess.run([sys.executable, str(repo / "python/examples/rtp_study.py"), "cartpole", "--quick",
                           "--out", str(out)], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    sizes = json.loads((out / "summary.json").read_text())
    assert [p["map"] for p in sizes["panels"]] == ["long", "heavy"]
    assert (out / "sets" / "R+-heavy.json").exists()


INTERRUPTIBLE = """
import signal, sys
signal.signal(signal.SIGINT, signal.default_int_handler)
sys.path.insert(0, {tests!r})
import gymnasium as gym, action_transfer as at
from test_callback import Corridor
env = lambda: gym.wrappers.TimeLimit(Corridor(), 50)
at.figure8(sys.argv[1], primary=env(), auxiliary={{"a": env()}},
           overrides={{"runs": 8, "learner.episodes": 500, "checkpoint_every": 100,
                      "auxiliary_solver.learner.episodes": 3000, "gymnasium.own_episodes": 3000}})
"""


def test_ctrl_c_stops_the_runner_and_the_same_call_continues(tmp_path, repo):
    import signal
    import sys
    import time

    script = tmp_path / "run.py"
    script.write_text(INTERRUPTIBLE.format(tests=str(repo / "python" / "tests")))
    out = tmp_path / "out"
    run = subprocess.Popen([sys.executable, str(script), str(out)], stderr=subprocess.PIPE, text=True)
    while not (out / "sets" / "O.json").exists() and run.poll() is None:
        time.sleep(0.05)
    run.send_signal(signal.SIGINT)
    _, stderr = run.communicate(timeout=120)
    assert run.returncode != 0 and "KeyboardInterrupt" in stderr, stderr
    assert not (out / "summary.json").exists()
    # The same call continues the directory to the results of a run never
    # interrupted.
    subprocess.run([sys.executable, str(script), str(out)], check=True)
    whole = tmp_path / "whole"
    subprocess.run([sys.executable, str(script), str(whole)], check=True)
    for sub in ("curves", "sets", "runs"):
        names = sorted(str(p.relative_to(out)) for p in (out / sub).rglob("*.*"))
        assert names == sorted(str(p.relative_to(whole)) for p in (whole / sub).rglob("*.*"))
        for name in names:
            assert (out / name).read_bytes() == (whole / name).read_bytes(), name
