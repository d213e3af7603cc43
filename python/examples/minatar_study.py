"""The deep-agent study: sets transferred from a DQN's Q-function on MinAtar.

For each game: an ``RTPDQN`` (``rtp_dqn.py``; its main network is exactly
SB3's DQN) learns an auxiliary variant of the game (no sticky actions, no
difficulty ramping). Its greedy rollouts on that variant are the states the
sets are taken over, through ``action_transfer.transfer_from``: **T** from
the main head, **R** from the main and the perturbed heads. The primary task
is the game as MinAtar ships it (sticky actions 0.1, difficulty ramping),
learned by the same DQN on:

* **full**: all 6 actions (``MinAtar/<Game>-v0``);
* **minimal**: the designers' minimal set (``-v1``), the answer key;
* **T** and **R**;
* **random**: a uniformly random subset of T's size, drawn per seed.

Re-admission is not offered: it is a property of the library's own
Q-learner (relevance-weighted exploration), not of SB3's DQN.

Every run is a job file written atomically, so a rerun resumes where it
stopped. A set equal to one already learned (T equal to the full set, say)
is not learned again: the runs are deterministic, so its job files are
that set's, marked ``same_as``, and the report says so. Results go to ``OUT/<game>/``: ``REPORT.md``, ``results.json``,
``curves.csv`` (return against frames, mean and standard error over seeds)
and ``return.png``.

    pip install ./python "stable-baselines3>=2" minatar matplotlib
    python python/examples/minatar_study.py --out docs/deep-agents --jobs 2
"""

from __future__ import annotations

import argparse
import io
import json
import math
import multiprocessing as mp
import sys
import time
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from action_transfer.benchmarks._study import write_atomic

sys.path.insert(0, str(Path(__file__).resolve().parent))

GAMES = {"breakout": "Breakout", "space_invaders": "SpaceInvaders"}
NAMES = ["NOOP", "LEFT", "UP", "RIGHT", "DOWN", "FIRE"]  # MinAtar's action map n, l, u, r, d, f
AUXILIARY = {"sticky_action_prob": 0.0, "difficulty_ramping": False}
SETS = ["full", "minimal", "T", "R", "random"]
BIN = 10_000


def dqn_settings(seed: int) -> dict[str, Any]:
    """One set of DQN hyperparameters for every run (none tuned per set)."""
    return dict(
        learning_rate=2.5e-4, buffer_size=100_000, learning_starts=5_000, batch_size=32, gamma=0.99,
        train_freq=4, target_update_interval=1_000, exploration_fraction=0.25, exploration_final_eps=0.01,
        policy_kwargs={"net_arch": [128, 128]}, seed=seed, device="cpu", verbose=0,
    )


def make(game: str, auxiliary: bool) -> gym.Env:
    from minatar.gym import register_envs

    if f"MinAtar/{GAMES[game]}-v0" not in gym.registry:
        register_envs()
    return gym.make(f"MinAtar/{GAMES[game]}-v0", **(AUXILIARY if auxiliary else {}))


def _run(frames: int, env: gym.Env, model: Any) -> tuple[list[tuple[int, float]], float, float]:
    from stable_baselines3.common.callbacks import BaseCallback

    ends: list[tuple[int, float]] = []

    class Record(BaseCallback):
        def __init__(self) -> None:
            super().__init__()
            self.total = 0.0

        def _on_step(self) -> bool:
            self.total += float(self.locals["rewards"][0])
            if self.locals["dones"][0]:
                ends.append((self.num_timesteps, self.total))
                self.total = 0.0
            return True

    wall, cpu = time.time(), time.process_time()
    model.learn(frames, callback=Record())
    return ends, time.time() - wall, time.process_time() - cpu


def auxiliary_job(game: str, frames: int, seed: int, states: int, values_path: Path) -> dict[str, Any]:
    import torch as th

    import action_transfer as at
    from rtp_dqn import RTPDQN

    th.set_num_threads(1)
    env = make(game, auxiliary=True)
    perturbation = at.Perturbation(heads=10, phi=0.1, seed=seed)
    model = RTPDQN("MlpPolicy", env, perturbation=perturbation, **dqn_settings(seed))
    ends, wall, cpu = _run(frames, env, model)
    walked = at.rollouts(make(game, auxiliary=True), model, episodes=states, seed=seed, max_steps=2_000)
    space = at.action_space_of(env, labels=NAMES)
    regular = at.transfer_from(model.main_q, walked, space=space)
    rtp = at.transfer_from(model.head_q, walked, method="rtp", perturbation=perturbation, space=space)
    # The values the sets were taken from, kept so that other rules (a tie
    # tolerance, say) can be measured on them without learning again.
    seen = np.concatenate(walked)
    buffer = io.BytesIO()
    np.savez_compressed(buffer, q=model.head_q(seen).astype(np.float32), fixed=perturbation.fixed(seen))
    write_atomic(values_path, buffer.getvalue())
    return {
        "frames": frames, "wall_s": wall, "cpu_s": cpu, "ends": ends,
        "states": int(sum(len(w) for w in walked)), "episodes": states,
        "T": json.loads(regular.to_json()), "R": json.loads(rtp.to_json()),
    }


def primary_job(game: str, actions: list[int], frames: int, seed: int) -> dict[str, Any]:
    import torch as th
    from stable_baselines3 import DQN

    import action_transfer as at

    th.set_num_threads(1)
    env = make(game, auxiliary=False)
    if len(actions) < env.action_space.n:
        env = at.ActionSubset(env, at.ActionSet(at.action_space_of(env), actions))
    model = DQN("MlpPolicy", env, **dqn_settings(seed))
    ends, wall, cpu = _run(frames, env, model)
    return {"frames": frames, "wall_s": wall, "cpu_s": cpu, "ends": ends, "actions": actions}


def _job(args: tuple[str, Path, tuple]) -> str:
    kind, path, rest = args
    if path.exists():
        return f"{path.name}: stored"
    result = auxiliary_job(*rest) if kind == "auxiliary" else primary_job(*rest)
    write_atomic(path, json.dumps(result))
    return f"{path.name}: {result['wall_s']:.0f} s"


def _pool_map(jobs: list, processes: int) -> None:
    if not jobs:
        return
    with mp.get_context("spawn").Pool(processes) as pool:
        for line in pool.imap_unordered(_job, jobs):
            print(line, flush=True)


def minimal_of(game: str) -> list[int]:
    from minatar.gym import register_envs

    if f"MinAtar/{GAMES[game]}-v1" not in gym.registry:
        register_envs()
    return list(gym.make(f"MinAtar/{GAMES[game]}-v1").unwrapped.action_set)


def curve(ends: list[tuple[int, float]], frames: int) -> np.ndarray:
    """Mean return of the episodes ending in each bin of BIN frames (NaN
    where none ends; carried from the bin before)."""
    out = np.full(frames // BIN, np.nan)
    for b in range(len(out)):
        inside = [r for f, r in ends if b * BIN < f <= (b + 1) * BIN]
        if inside:
            out[b] = np.mean(inside)
        elif b:
            out[b] = out[b - 1]
    return out


class _StoredFixed:
    """The heads' fixed regions at the stored states, indexed by state."""

    def __init__(self, fixed: np.ndarray, phi: float) -> None:
        self.stored, self.heads, self.phi = fixed, fixed.shape[1], phi

    def fixed(self, index: Any) -> np.ndarray:
        return self.stored[np.asarray(index)]


TIES = [0.001, 0.01, 0.03, 0.1]


def tie_tolerance_table(path: Path) -> list[str]:
    """T and R from the stored values with the values within e of a state's
    maximum tied (the first in index order kept): the sets only, not
    learned."""
    import action_transfer as at

    if not path.exists():
        return []
    data = np.load(path)
    q, fixed = data["q"].astype(np.float64), data["fixed"]
    space = at.ActionSpace(NAMES, [(n, a, None) for a, n in enumerate(NAMES)])
    states = np.arange(len(q))
    main = q[:, 0]
    spread = np.median(main.max(axis=1) - main.min(axis=1))
    lines = [
        f"Sets from the same values with a tie tolerance `ties=e` (values within e of a state's maximum tied, "
        f"the first in index order kept; NOOP is first). The main head's values: median |Q| "
        f"{np.median(np.abs(main)):.3g}, median spread of a state's values {spread:.3g}. "
        "These sets were not learned with.",
        "",
        "| ties | T | R |",
        "|---|---|---|",
    ]
    for e in [0.0, *TIES]:
        t = at.transfer_from(main, space=space, ties=e) if e else at.transfer_from(main, space=space)
        r = at.transfer_from(lambda i: q[i], states, method="rtp", perturbation=_StoredFixed(fixed, 0.1),
                             space=space, ties=e if e else "index")
        lines.append(f"| {e:g} | {', '.join(t.labels)} | {', '.join(r.labels)} |")
    return lines + [""]


def report(game: str, directory: Path, args: argparse.Namespace) -> None:
    aux = json.loads((directory / "jobs" / "auxiliary.json").read_text())
    minimal = minimal_of(game)
    rows = []
    curves: dict[str, np.ndarray] = {}
    for name in SETS:
        runs = [json.loads((directory / "jobs" / f"{name}-{s}.json").read_text()) for s in args.seeds]
        c = np.stack([curve(r["ends"], args.frames) for r in runs])
        curves[name] = c
        rows.append((name, runs))
    full_final = float(np.nanmean(curves["full"][:, -1]))
    lines = [f"# MinAtar {GAMES[game]}: sets transferred from a DQN", ""]
    lines += [
        f"Auxiliary task: {GAMES[game]} with sticky actions 0 and no difficulty ramping, learned by RTPDQN "
        f"(10 heads, phi 0.1, regions: each distinct board) for {aux['frames']:,} frames "
        f"({aux['wall_s']:.0f} s wall, {aux['cpu_s']:.0f} s CPU). The sets are taken over "
        f"{aux['states']:,} states of {aux['episodes']} greedy rollouts on the auxiliary task.",
        "",
        f"Primary task: {GAMES[game]} as shipped (sticky actions 0.1, difficulty ramping), SB3 DQN "
        f"(MLP 128-128), {args.frames:,} frames per run, seeds {', '.join(map(str, args.seeds))}. "
        f"Return: the mean return of the episodes ending in each {BIN:,}-frame bin; the final return is the last bin's.",
        "",
        f"Minimal set (the answer key): {', '.join(NAMES[a] for a in minimal)}.",
        "",
        "| set | actions | final return (mean ± s.e.) | frames to 80% of full's final | CPU s per run |",
        "|---|---|---|---|---|",
    ]
    summary = {}
    for name, runs in rows:
        c = curves[name]
        mean = np.nanmean(c, axis=0)
        se = np.nanstd(c, axis=0, ddof=1) / math.sqrt(c.shape[0]) if c.shape[0] > 1 else np.zeros_like(mean)
        reach = np.flatnonzero(mean >= 0.8 * full_final)
        frames_to = int((reach[0] + 1) * BIN) if len(reach) else None
        actions = sorted({tuple(r["actions"]) for r in runs})
        shown = "; ".join(", ".join(NAMES[a] for a in acts) for acts in actions)
        if name == "random":
            shown = f"{len(actions[0])} drawn per seed: {shown}"
        cpu = np.mean([r["cpu_s"] for r in runs])
        same = sorted({r["same_as"].rsplit("-", 1)[0] for r in runs if "same_as" in r})
        if same:
            shown += f" (= {', '.join(same)}: the same runs)"
        lines.append(f"| {name} | {shown} | {mean[-1]:.2f} ± {se[-1]:.2f} | "
                     f"{'not reached' if frames_to is None else f'{frames_to:,}'} | {cpu:.0f} |")
        summary[name] = {"actions": [list(a) for a in actions], "final_mean": float(mean[-1]),
                         "final_se": float(se[-1]), "frames_to_80pct_of_full": frames_to,
                         "mean": mean.tolist(), "se": se.tolist(), "cpu_s": float(cpu),
                         "same_runs_as": same}
    t_rel = {e["label"]: e["relevance"] for e in aux["T"]["actions"]}
    r_rel = {e["label"]: e["relevance"] for e in aux["R"]["actions"]}
    lines += ["", "Relevance of the kept actions (share of the rollout states where each is greedy):", "",
              "| action | T | R |", "|---|---|---|"]
    for label in NAMES:
        if label in t_rel or label in r_rel:
            lines.append(f"| {label} | {t_rel.get(label, 0):.3f} | {r_rel.get(label, 0):.3f} |")
    lines += ["", f"Auxiliary frames, the cost of T and R: {aux['frames']:,} (the primary runs take {args.frames:,} each).", ""]
    ties = tie_tolerance_table(directory / "jobs" / "auxiliary-q.npz")
    if ties:
        lines += ties
    write_atomic(directory / "REPORT.md", "\n".join(lines))
    write_atomic(directory / "results.json", json.dumps({
        "game": game, "frames": args.frames, "seeds": args.seeds, "bin": BIN, "minimal": minimal,
        "auxiliary": {k: aux[k] for k in ("frames", "wall_s", "cpu_s", "states", "episodes", "T", "R")},
        "sets": summary}, indent=1))
    header = "frames," + ",".join(f"{n}_mean,{n}_se" for n in SETS)
    body = [header] + [
        f"{(b + 1) * BIN}," + ",".join(f"{summary[n]['mean'][b]:.6g},{summary[n]['se'][b]:.6g}" for n in SETS)
        for b in range(args.frames // BIN)
    ]
    write_atomic(directory / "curves.csv", "\n".join(body) + "\n")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4))
    x = (np.arange(args.frames // BIN) + 1) * BIN
    for n in SETS:
        m, s = np.array(summary[n]["mean"]), np.array(summary[n]["se"])
        ax.plot(x, m, label=n)
        ax.fill_between(x, m - s, m + s, alpha=0.2)
    ax.set_xlabel("frames")
    ax.set_ylabel("return")
    ax.set_title(f"MinAtar {GAMES[game]}")
    ax.legend()
    fig.tight_layout()
    picture = io.BytesIO()
    fig.savefig(picture, format="png", dpi=100)
    plt.close(fig)
    write_atomic(directory / "return.png", picture.getvalue())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--games", nargs="+", default=list(GAMES), choices=list(GAMES))
    parser.add_argument("--frames", type=int, default=200_000, help="frames per primary run")
    parser.add_argument("--aux-frames", type=int, default=300_000, help="frames of the auxiliary run")
    parser.add_argument("--states", type=int, default=20, help="greedy rollouts the sets are taken over")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--out", type=Path, default=Path("results/deep-agents"))
    args = parser.parse_args()
    started, cpu = time.time(), time.process_time()
    first, second = [], []
    minimal = {game: minimal_of(game) for game in args.games}
    for game in args.games:
        d = args.out / game / "jobs"
        first.append(("auxiliary", d / "auxiliary.json", (game, args.aux_frames, 0, args.states, d / "auxiliary-q.npz")))
        full = list(range(6))
        for seed in args.seeds:
            first.append(("primary", d / f"full-{seed}.json", (game, full, args.frames, seed)))
            first.append(("primary", d / f"minimal-{seed}.json", (game, minimal[game], args.frames, seed)))
    _pool_map(first, args.jobs)
    copies = []
    for game in args.games:
        d = args.out / game / "jobs"
        aux = json.loads((d / "auxiliary.json").read_text())
        t = [NAMES.index(e["label"]) for e in aux["T"]["actions"]]
        r = [NAMES.index(e["label"]) for e in aux["R"]["actions"]]
        # A set that another one equals learns nothing new (the runs are
        # deterministic): its runs are that set's, and its job says so.
        learned = {}
        for seed in args.seeds:
            learned[(tuple(range(6)), seed)] = d / f"full-{seed}.json"
            learned.setdefault((tuple(minimal[game]), seed), d / f"minimal-{seed}.json")
        for seed in args.seeds:
            rng = np.random.default_rng(1000 + seed)
            drawn = sorted(int(a) for a in rng.choice(6, size=len(t), replace=False))
            for name, actions in (("T", t), ("R", r), ("random", drawn)):
                path = d / f"{name}-{seed}.json"
                same = learned.get((tuple(actions), seed))
                if same is not None:
                    copies.append((same, path))
                else:
                    learned[(tuple(actions), seed)] = path
                    second.append(("primary", path, (game, actions, args.frames, seed)))
    _pool_map(second, args.jobs)
    for source, path in copies:
        if not path.exists():
            write_atomic(path, json.dumps({**json.loads(source.read_text()), "same_as": source.stem}))
    for game in args.games:
        report(game, args.out / game, args)
    print(f"done in {time.time() - started:.0f} s wall (this process {time.process_time() - cpu:.0f} s CPU; "
          f"the runs' CPU is in each report)")


if __name__ == "__main__":
    main()
