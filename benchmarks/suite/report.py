"""The printed summary of a run: the machine, one table per benchmark, the target checks."""

from __future__ import annotations

import numpy as np
import pandas as pd

from .common import COLUMNS


def _fmt(v: float) -> str:
    if v == 0 or not np.isfinite(v):
        return f"{v:g}"
    if abs(v) >= 1e5 or abs(v) < 1e-3:
        return f"{v:.3e}"
    return f"{v:.4g}"


def cfg_cap(rows: pd.DataFrame) -> int:
    """The reference's trajectory cap, read back from its notes ("timed N of M ...")."""
    return int(rows.note.iloc[0].split()[1])


def report(frame: pd.DataFrame, machine: dict) -> str:
    """The printed summary: machine, one table per benchmark, and the target checks."""
    lines = ["# SAEM benchmarks", ""]
    lines += [f"- {k}: {v}" for k, v in machine.items()]
    show = frame.copy()
    show["value"] = show["value"].map(_fmt)
    show["meets_target"] = show["meets_target"].map({True: "yes", False: "NO"}).fillna("")
    for bench, part in show.groupby("benchmark", sort=False):
        lines += ["", f"## {bench}", ""]
        if bench == "throughput":
            wide = part[
                part.metric.isin(
                    [
                        "steps_per_s_best",
                        "steps_per_s_median",
                        "speedup_vs_reference",
                        "speedup_vs_vectorized",
                    ]
                )
            ]
            wide = wide.assign(impl=wide.implementation + "/" + wide.threads.astype(str) + "t")
            table = wide.pivot_table(
                index=["env", "m", "impl"], columns="metric", values="value", aggfunc="first", sort=False
            ).reset_index()
            lines.append(table.to_markdown(index=False))
            ext = part[part.extrapolated]
            if len(ext):
                lines += [
                    "",
                    f"reference at m in {sorted(set(ext.m))}: at most {cfg_cap(ext)} trajectories timed "
                    "per repetition, rate per step extrapolated (column `extrapolated`)",
                ]
        else:
            cols = [c for c in COLUMNS if c not in ("benchmark", "extrapolated")]
            part = part.assign(note=part.note.str.slice(0, 50))
            lines.append(part[cols].to_markdown(index=False))
    checked = frame[frame.target != ""]
    lines += ["", "## targets", ""]
    if len(checked):
        summary = checked.assign(
            check=checked.benchmark + ":" + checked.metric,
            value=checked.value.map(_fmt),
            met=checked.meets_target.map({True: "yes", False: "NO"}),
        )
        lines.append(
            summary[["check", "env", "m", "implementation", "threads", "value", "target", "met"]].to_markdown(
                index=False
            )
        )
        n_bad = int((~checked.meets_target.astype(bool)).sum())
        lines += ["", f"{len(checked) - n_bad} of {len(checked)} target checks met"]
    else:
        lines.append("no target checks in this run")
    return "\n".join(lines)
