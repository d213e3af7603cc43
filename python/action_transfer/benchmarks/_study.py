"""The study protocol shared by the benchmarks: auxiliary tasks, the sets
transferred from them, and learning curves of every set on every primary
task, written to a results directory that a rerun resumes.

A study is data (:class:`Study`): its auxiliary and primary tasks, each a
function from a layout seed to a Gymnasium environment whose observation
the tabular learner takes (a ``Discrete`` index, or an observation with a
feature hook), and the learner's settings. :func:`run` does the rest, the
same way for every benchmark:

1. **Transfer.** The auxiliary tasks are learned (one run each, all of them
   given to ``transfer`` at once, so the set is the union of their sets):
   T is the regular set, R the RTP set.
2. **Sets.** F (every action), T, R, T+ (T with re-admission of the
   excluded actions), a random subset of T's size (drawn afresh for every
   run), and the designers' set where the benchmark has one. T, T+ and R
   learn with their transferred relevances (exploration in proportion to
   them, as ``learn`` explores a transferred set); the others uniformly.
3. **Runs.** Each set learns each primary task ``runs`` times; run ``i``
   faces layout ``i`` (the same layouts for every set: common random
   numbers) and draws its learner's stream from seed ``i``. Every run is
   one job, written to ``jobs/`` when it ends, so an interrupted study
   resumes where it stopped; jobs run on ``jobs`` worker processes.
4. **Report.** Success rate and mean return against episodes and against
   environment steps (mean and standard error over the runs), episodes and
   steps to 50% and 90% success, the kept actions by name, and the
   auxiliary cost beside the primaries'.
"""

from __future__ import annotations

import hashlib
import json
import math
import multiprocessing
import os
import random
import sys
import tempfile
import time
import warnings
from dataclasses import dataclass, field
from typing import Any, Callable, Optional, Sequence, Union

import numpy as np

#: The sets every primary task learns with, in report order.
SETS = ("F", "T", "R", "T+", "random", "designers")


@dataclass(frozen=True)
class Task:
    """One environment of a study.

    Attributes:
        name: Its short name in reports (``"Room-15x15"``).
        make: A function from a layout seed to the environment, its
            observations ready for the tabular learner.
        features: None, or the ``(f, n, k)`` feature hook ``transfer`` and
            ``learn`` take for its observations.
        episodes: Learning episodes (per run for a primary; for the
            auxiliary run of an auxiliary task).
        designers: The designers' set, as action names (the labels of the
            task's action space); empty when there is none.
        designers_source: Where the designers' set comes from, for the
            report.
        state: How its state is coded, for the report.
    """

    name: str
    make: Callable[[int], Any]
    episodes: int
    features: Optional[tuple[Callable[[Any], Any], int, int]] = None
    designers: tuple[str, ...] = ()
    designers_source: str = ""
    state: str = ""


@dataclass(frozen=True)
class Study:
    """A benchmark study: see the module docs.

    Attributes:
        name: The benchmark (``"minigrid"``).
        auxiliaries: The auxiliary tasks; ``auxiliary_layouts`` layouts of
            each.
        primaries: The primary tasks.
        runs: Runs per set and primary.
        checkpoint_every: Episodes between scores.
        eval_episodes: Greedy scoring episodes per score.
        success: ``learn``'s ``success`` rule.
        learner: Keyword arguments of ``learn`` (gamma, initial_q, ...).
        auxiliary: Keyword arguments of ``transfer``.
        readmit: ``learn``'s ``readmit`` for T+.
        auxiliary_layouts: Layout seeds of each auxiliary task.
        notes: Lines for the report on what the study chose.
    """

    name: str
    auxiliaries: tuple[Task, ...]
    primaries: tuple[Task, ...]
    runs: int
    checkpoint_every: int
    eval_episodes: int
    success: Callable[..., Any]
    learner: dict[str, Any]
    auxiliary: dict[str, Any]
    readmit: dict[str, Any]
    auxiliary_layouts: tuple[int, ...] = (0, 1)
    notes: tuple[str, ...] = field(default_factory=tuple)


def require(package: str) -> Any:
    """Imports ``package`` (a benchmark's, which registers its
    environments), or raises ``ImportError`` saying how to install it."""
    import importlib

    try:
        return importlib.import_module(package)
    except ImportError as e:
        raise ImportError(f"the benchmark needs {package}: pip install \"action-transfer[benchmarks]\" "
                          f"(or pip install {package}); importing it failed: {e}") from None


def _digest(study: Study) -> str:
    """What the jobs' results depend on, as a short digest: a job file of
    another configuration is not resumed."""
    desc = {
        "name": study.name,
        "auxiliaries": [(t.name, t.episodes) for t in study.auxiliaries],
        "layouts": study.auxiliary_layouts,
        "primaries": [(t.name, t.episodes, t.designers) for t in study.primaries],
        "runs": study.runs,
        "checkpoint_every": study.checkpoint_every,
        "eval_episodes": study.eval_episodes,
        "learner": study.learner,
        "auxiliary": study.auxiliary,
        "readmit": study.readmit,
    }
    return hashlib.sha256(json.dumps(desc, sort_keys=True, default=str).encode()).hexdigest()[:16]


def write_atomic(path: str, contents: Union[str, bytes]) -> None:
    """Writes ``contents`` (text, or bytes such as a picture) to ``path``
    through a temporary file in the same directory, renamed over it: a
    reader sees the old file or the new one."""
    directory = os.path.dirname(os.path.abspath(path))
    os.makedirs(directory, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=directory, prefix=".tmp-")
    try:
        with os.fdopen(fd, "wb" if isinstance(contents, bytes) else "w") as f:
            f.write(contents)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def _log(message: str) -> None:
    print(message, file=sys.stderr, flush=True)


def _transfer(study: Study) -> dict[str, Any]:
    """The auxiliary runs: T and R as action names, with relevances,
    warnings and cost."""
    import action_transfer as at

    out: dict[str, Any] = {}
    envs = [t.make(layout) for t in study.auxiliaries for layout in study.auxiliary_layouts]
    features = {t.features for t in study.auxiliaries}
    if len(features) != 1:
        raise ValueError(f"{study.name}: the auxiliary tasks must share one feature hook")
    (hook,) = features
    for method, key in (("regular", "T"), ("rtp", "R")):
        start_cpu, start = time.process_time(), time.perf_counter()
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            s = at.transfer(envs, method=method, episodes=study.auxiliaries[0].episodes, seed=1,
                            features=hook, **study.auxiliary)
        labels = labels_of(s.space)
        out[key] = {
            "actions": list(s.labels),
            "relevance": [float(r) for r in s.relevance],
            "warnings": [str(w.message) for w in caught if issubclass(w.category, at.TransferWarning)],
            "cpu_seconds": time.process_time() - start_cpu,
            "wall_seconds": time.perf_counter() - start,
            "steps": _aux_steps(s),
            "json": s.to_json(),
        }
        _log(f"{study.name}: {key} from {len(envs)} auxiliary tasks keeps {len(s.actions)} of {len(labels)} "
             f"actions in {out[key]['cpu_seconds']:.1f} CPU s: {', '.join(out[key]['actions'])}")
    for env in envs:
        env.close()
    return out


def labels_of(space: Any) -> list[str]:
    """The labels of an ``ActionSpace``'s actions, in order."""
    return [label for label, _, _ in space.actions]


def _aux_steps(s: Any) -> Optional[int]:
    """The environment steps of the auxiliary runs behind set ``s``: its
    diagnostics' ``steps``, summed over the sources of a union (whose
    diagnostics are ``{"sources": {name: diagnostics}, ...}``); None when
    the set has no diagnostics."""
    d = s.diagnostics
    if not d:
        return None
    runs = d["sources"].values() if "sources" in d else [d]
    return sum(int(run["steps"]) for run in runs)


def _set_actions(study: Study, primary: Task, name: str, transferred: dict[str, Any], labels: Sequence[str],
                 run: int) -> Optional[list[int]]:
    """The actions (indices into ``labels``) that set ``name`` keeps on
    ``primary`` for run ``run``; None for F (every action)."""
    index = {label: i for i, label in enumerate(labels)}
    if name == "F":
        return None
    if name in ("T", "T+"):
        return sorted(index[a] for a in transferred["T"]["actions"])
    if name == "R":
        return sorted(index[a] for a in transferred["R"]["actions"])
    if name == "random":
        size = len(transferred["T"]["actions"])
        rng = random.Random(f"{study.name}/{primary.name}/random/{run}")
        return sorted(rng.sample(range(len(labels)), size))
    if name == "designers":
        missing = [a for a in primary.designers if a not in index]
        if missing:
            raise ValueError(f"{primary.name}: the designers' actions {missing} are not in its action space")
        return sorted(index[a] for a in primary.designers)
    raise ValueError(f"unknown set {name!r}")


#: The study whose jobs run: set by :func:`run` before its worker
#: processes fork, so that a job names its task by index and nothing of the
#: study (its functions) has to be pickled.
_RUNNING: Optional[Study] = None


def _relevance(study: Study, name: str, transferred: dict[str, Any], labels: Sequence[str],
               actions: Optional[list[int]]) -> Optional[list[float]]:
    """The relevance set ``name`` learns with (its exploratory actions are
    drawn in proportion to it, as ``learn`` draws them for a transferred
    set): the transferred relevances for T, T+ and R, aligned with
    ``actions``; None (uniform) for the others."""
    key = {"T": "T", "T+": "T", "R": "R"}.get(name)
    if key is None or actions is None:
        return None
    of = dict(zip(transferred[key]["actions"], transferred[key]["relevance"]))
    return [float(of[labels[a]]) for a in actions]


def _job(args: tuple[int, str, Optional[list[int]], Optional[list[float]], int]) -> dict[str, Any]:
    """One run of one set on one primary task of the running study."""
    import action_transfer as at

    p, set_name, actions, relevance, run = args
    study = _RUNNING
    assert study is not None, "a job runs inside run()"
    primary = study.primaries[p]
    env, eval_env = primary.make(run), primary.make(run)
    space = at.action_space_of(env)
    action_set = None if actions is None else at.ActionSet(space, actions, relevance)
    kw = dict(study.learner)
    # T+ is T with re-admission; a T that keeps every action has nothing to
    # re-admit, and T+ is then T.
    if set_name == "T+" and actions is not None and len(actions) < len(space):
        kw["readmit"] = study.readmit
    start_cpu, start = time.process_time(), time.perf_counter()
    curves = at.learn(env, action_set, episodes=primary.episodes, runs=1, seed=run,
                      checkpoint_every=study.checkpoint_every, eval_env=eval_env,
                      eval_episodes=study.eval_episodes, features=primary.features, success=study.success, **kw)
    cpu, wall = time.process_time() - start_cpu, time.perf_counter() - start
    # Episodes a wrapper of the benchmark had to end itself (MiniHack's
    # undecodable messages), learning and scoring together.
    ended = sum(getattr(e, "undecodable", 0) for e in (env, eval_env))
    env.close()
    eval_env.close()
    return {
        "primary": primary.name,
        "set": set_name,
        "run": run,
        "actions": None if action_set is None else list(action_set.labels),
        "relevance": relevance,
        "episodes": curves.episodes.tolist(),
        "steps": curves.checkpoint_steps[0].tolist(),
        "values": curves.values[0].tolist(),
        "success": None if curves.success is None else curves.success[0].tolist(),
        "cpu_seconds": cpu,
        "wall_seconds": wall,
        "ended_by_wrapper": ended,
    }


def run(study: Study, out: str, jobs: int = 2) -> dict[str, Any]:
    """Runs ``study`` into the directory ``out`` (created; job files of an
    earlier run of the same configuration are kept and not rerun) and
    writes ``results.json``, ``REPORT.md``, ``curves/*.csv`` and, with
    matplotlib installed, ``success.png``. Returns the results."""
    import action_transfer as at

    os.makedirs(os.path.join(out, "jobs"), exist_ok=True)
    digest = _digest(study)
    transfer_file = os.path.join(out, "jobs", f"transfer-{digest}.json")
    if os.path.exists(transfer_file):
        with open(transfer_file) as f:
            transferred = json.load(f)
        _log(f"{study.name}: the transferred sets from {transfer_file}")
    else:
        transferred = _transfer(study)
        write_atomic(transfer_file, json.dumps(transferred, indent=1))
    todo, done = [], {}
    for p, primary in enumerate(study.primaries):
        probe = primary.make(0)
        labels = labels_of(at.action_space_of(probe))
        probe.close()
        for set_name in SETS:
            if set_name == "designers" and not primary.designers:
                continue
            for r in range(study.runs):
                path = os.path.join(out, "jobs", f"{digest}-{primary.name}-{set_name}-{r}.json")
                actions = _set_actions(study, primary, set_name, transferred, labels, r)
                relevance = _relevance(study, set_name, transferred, labels, actions)
                kept = None if actions is None else [labels[a] for a in actions]
                if os.path.exists(path):
                    with open(path) as f:
                        job = json.load(f)
                    # A job learned with another set (the transferred sets
                    # were made again, differently) is learned again.
                    if job.get("actions") == kept and job.get("relevance") == relevance:
                        done[path] = job
                        continue
                todo.append((path, (p, set_name, actions, relevance, r)))
    total = len(todo) + len(done)
    _log(f"{study.name}: {total} runs, {len(done)} done before, {len(todo)} to go on {jobs} processes")
    start = time.perf_counter()
    global _RUNNING
    _RUNNING = study
    try:
        if jobs == 1 or len(todo) <= 1 or "fork" not in multiprocessing.get_all_start_methods():
            results: Any = map(_job, [a for _, a in todo])
            pool = None
        else:
            pool = multiprocessing.get_context("fork").Pool(jobs)
            results = pool.imap(_job, [a for _, a in todo])
        try:
            for (path, _), result in zip(todo, results):
                write_atomic(path, json.dumps(result))
                done[path] = result
                final = result["success"][-1] if result["success"] is not None else float("nan")
                _log(f"[{len(done)}/{total}] {result['primary']} {result['set']} run {result['run']}: "
                     f"final success {final:.2f} ({result['cpu_seconds']:.1f} CPU s; "
                     f"{time.perf_counter() - start:.0f} s elapsed)")
        finally:
            if pool is not None:
                pool.terminate()
                pool.join()
    finally:
        _RUNNING = None
    results = summarise(study, transferred, list(done.values()))
    write_atomic(os.path.join(out, "results.json"), json.dumps(results, indent=1) + "\n")
    from . import _report

    _report.write(study, results, out)
    return results


def _mean_se(rows: list[list[float]]) -> tuple[list[float], list[float]]:
    a = np.asarray(rows, dtype=np.float64)
    mean = a.mean(axis=0)
    se = a.std(axis=0, ddof=1) / math.sqrt(a.shape[0]) if a.shape[0] > 1 else np.zeros_like(mean)
    return mean.tolist(), se.tolist()


def _first(episodes: list[int], steps: list[float], mean: list[float], level: float) -> tuple[Optional[int], Optional[float]]:
    for e, s, m in zip(episodes, steps, mean):
        if m >= level:
            return e, s
    return None, None


def summarise(study: Study, transferred: dict[str, Any], jobs: list[dict[str, Any]]) -> dict[str, Any]:
    """The study's results: per primary and set, the mean curves and the
    summary figures; the transferred sets with their cost."""
    primaries = {}
    for primary in study.primaries:
        sets = {}
        for set_name in SETS:
            mine = sorted((j for j in jobs if j["primary"] == primary.name and j["set"] == set_name),
                          key=lambda j: j["run"])
            if not mine:
                continue
            episodes = mine[0]["episodes"]
            if any(j["episodes"] != episodes for j in mine):
                raise ValueError(f"{primary.name} {set_name}: the runs' checkpoints differ")
            success, success_se = _mean_se([j["success"] for j in mine])
            ret, ret_se = _mean_se([j["values"] for j in mine])
            steps = np.asarray([j["steps"] for j in mine], dtype=np.float64).mean(axis=0).tolist()
            figures = {}
            for level in (0.5, 0.9):
                e, s = _first(episodes, steps, success, level)
                figures[f"episodes_to_{int(level * 100)}"] = e
                figures[f"steps_to_{int(level * 100)}"] = s
            sets[set_name] = {
                "runs": len(mine),
                "size": len(mine[0]["actions"]) if mine[0]["actions"] is not None else None,
                "actions": mine[0]["actions"] if set_name != "random" else None,
                "episodes": episodes,
                "steps": steps,
                "success": success,
                "success_se": success_se,
                "return": ret,
                "return_se": ret_se,
                "final_success": success[-1],
                "final_success_se": success_se[-1],
                **figures,
                "cpu_seconds": sum(j["cpu_seconds"] for j in mine),
                "steps_total": sum(j["steps"][-1] for j in mine),
                "ended_by_wrapper": sum(j.get("ended_by_wrapper", 0) for j in mine),
            }
        primaries[primary.name] = {
            "episodes": primary.episodes,
            "state": primary.state,
            "designers_source": primary.designers_source,
            "sets": sets,
        }
    return {
        "study": study.name,
        "runs": study.runs,
        "auxiliaries": [t.name for t in study.auxiliaries],
        "auxiliary_layouts": list(study.auxiliary_layouts),
        "auxiliary_episodes": study.auxiliaries[0].episodes,
        "transferred": {k: {kk: vv for kk, vv in v.items() if kk != "json"} for k, v in transferred.items()},
        "primaries": primaries,
    }
