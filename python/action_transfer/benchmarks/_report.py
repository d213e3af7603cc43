"""A study's results as files: ``REPORT.md`` (tables), ``curves/*.csv``
(mean curves) and, where matplotlib is installed, ``success.png``."""

from __future__ import annotations

import csv
import io
import os
from typing import Any, Optional

from ._study import SETS, Study, write_atomic

#: How each set is named in the report.
SET_NAMES = {
    "F": "F (every action)",
    "T": "T (regular transfer)",
    "R": "R (RTP)",
    "T+": "T+ (T with re-admission)",
    "random": "random subset of T's size",
    "designers": "designers' set",
}


def _number(x: Optional[float], digits: int = 2) -> str:
    return "never" if x is None else f"{x:.{digits}f}"


def _count(x: Optional[float]) -> str:
    return "never" if x is None else f"{x:,.0f}"


def write(study: Study, results: dict[str, Any], out: str) -> None:
    """Writes the report, the curves and the picture of ``results``."""
    curves = os.path.join(out, "curves")
    for primary, entry in results["primaries"].items():
        for set_name, r in entry["sets"].items():
            buf = io.StringIO()
            w = csv.writer(buf, lineterminator="\n")
            w.writerow(["episode", "steps", "success", "success_se", "return", "return_se"])
            for row in zip(r["episodes"], r["steps"], r["success"], r["success_se"], r["return"], r["return_se"]):
                w.writerow([row[0], f"{row[1]:.1f}", *(f"{v:.6f}" for v in row[2:])])
            write_atomic(os.path.join(curves, f"{primary}-{set_name}.csv"), buf.getvalue())
    write_atomic(os.path.join(out, "REPORT.md"), report(study, results))
    try:
        plot(results, os.path.join(out, "success.png"))
    except ImportError:
        pass


def report(study: Study, results: dict[str, Any]) -> str:
    """``REPORT.md``: the transferred sets, then per primary task a table
    of every set's figures."""
    lines = [f"# {study.name}: action transfer on the benchmark", ""]
    lines += [
        f"Auxiliary tasks: {', '.join(results['auxiliaries'])}, layouts {results['auxiliary_layouts']} of each, "
        f"{results['auxiliary_episodes']:,} episodes per auxiliary run. {results['runs']} runs per set and primary "
        "task; mean ± standard error over the runs.",
        "",
        "## Transferred sets",
        "",
        "| set | size | actions (relevance) | auxiliary steps | CPU s |",
        "|---|---|---|---|---|",
    ]
    for key in ("T", "R"):
        t = results["transferred"][key]
        kept = ", ".join(f"{a} ({r:.2f})" for a, r in zip(t["actions"], t["relevance"]))
        lines.append(f"| {key} | {len(t['actions'])} | {kept} | {_count(t['steps'])} | {t['cpu_seconds']:.1f} |")
    for key in ("T", "R"):
        for w in results["transferred"][key]["warnings"]:
            lines.append(f"\n- {key} warning: {w}")
    lines.append("")
    for primary, entry in results["primaries"].items():
        lines += [
            f"## {primary}",
            "",
            f"{entry['episodes']:,} episodes per run. State: {entry['state']}."
            + (f" Designers' set: {entry['designers_source']}." if entry["designers_source"] else ""),
            "",
            "| set | size | final success | episodes to 50% | episodes to 90% | steps to 50% | steps to 90% "
            "| final return | CPU s (all runs) |",
            "|---|---|---|---|---|---|---|---|---|",
        ]
        for set_name in SETS:
            r = entry["sets"].get(set_name)
            if r is None:
                continue
            size = "all" if r["size"] is None else str(r["size"])
            lines.append(
                f"| {SET_NAMES[set_name]} | {size} | {r['final_success']:.2f} ± {r['final_success_se']:.2f} "
                f"| {_count(r['episodes_to_50'])} | {_count(r['episodes_to_90'])} "
                f"| {_count(r['steps_to_50'])} | {_count(r['steps_to_90'])} "
                f"| {r['return'][-1]:.3f} ± {r['return_se'][-1]:.3f} | {r['cpu_seconds']:.1f} |"
            )
        ended = {k: r["ended_by_wrapper"] for k, r in entry["sets"].items() if r.get("ended_by_wrapper")}
        if ended:
            lines += ["", "Episodes the benchmark's wrapper ended (a message MiniHack could not decode), all runs: "
                      + ", ".join(f"{k} {n:,}" for k, n in ended.items()) + "."]
        designers = entry["sets"].get("designers")
        if designers is not None:
            lines += ["", f"Designers' set: {', '.join(designers['actions'])}."]
        lines.append("")
    if study.notes:
        lines += ["## Choices", ""] + [f"- {n}" for n in study.notes] + [""]
    return "\n".join(lines)


def plot(results: dict[str, Any], path: str) -> None:
    """Success rate against episodes (top row) and against environment
    steps (bottom row), one column per primary task, one line per set with
    its standard-error band. Needs matplotlib."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    primaries = list(results["primaries"].items())
    fig, axes = plt.subplots(2, len(primaries), figsize=(4.2 * len(primaries), 7), squeeze=False)
    colours = dict(zip(SETS, ("black", "tab:blue", "tab:red", "tab:purple", "tab:gray", "tab:green")))
    # Sets that learn alike (T, R and the designers' set are often the same
    # actions) stay visible: each its own dash.
    styles = dict(zip(SETS, ("-", "--", ":", "-", "-", "-.")))
    for col, (primary, entry) in enumerate(primaries):
        for row, x_key in enumerate(("episodes", "steps")):
            ax = axes[row][col]
            for set_name, r in entry["sets"].items():
                x = np.asarray(r[x_key], dtype=float)
                m, se = np.asarray(r["success"]), np.asarray(r["success_se"])
                ax.plot(x, m, color=colours[set_name], ls=styles[set_name], label=set_name, lw=1.6)
                ax.fill_between(x, m - se, m + se, color=colours[set_name], alpha=0.15, lw=0)
            ax.set_ylim(-0.02, 1.02)
            ax.set_xlabel("episodes" if x_key == "episodes" else "environment steps")
            if col == 0:
                ax.set_ylabel("success rate (greedy policy)")
            if row == 0:
                ax.set_title(primary)
    axes[0][0].legend(loc="upper left", fontsize=8)
    fig.suptitle(f"{results['study']}: success of each action set, mean ± s.e. of {results['runs']} runs")
    fig.tight_layout()
    picture = io.BytesIO()
    fig.savefig(picture, format="png", dpi=90)
    plt.close(fig)
    write_atomic(path, picture.getvalue())
