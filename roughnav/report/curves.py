"""Training curves read back from MLflow: Appendix D's one-step success per relabel proportion.

Each controller training unit logs ``eval/one_step_success`` (generated goals) and
``eval/one_step_success_true_goal`` against env steps, and its resolved config as params
(``resolved.relabel_proportion``); the figure draws one line per unit, labelled by its
proportion (and group when several).
"""

from __future__ import annotations

from pathlib import Path

import pandas as pd

from roughnav.report.plotting import plt, save_figure

METRICS = ("eval/one_step_success", "eval/one_step_success_true_goal")
COLUMNS = ("unit", "p", "method", "group", "seed", "metric", "step", "value")


def training_curves(uri: str, parent_run_id: str, experiment_id: str) -> pd.DataFrame:
    """One row per (controller training unit, metric, step): unit, p, group, metric, step, value."""
    from roughnav.tracking import _client, unit_runs

    runs = unit_runs(uri, parent_run_id, experiment_id, "train")
    if runs.empty or "params.component" not in runs:
        return pd.DataFrame(columns=list(COLUMNS))
    runs = runs[runs["params.component"] == "controller"]
    client = _client(uri)
    rows = []
    for _, run in runs.iterrows():
        p = float(run.get("params.resolved.relabel_proportion", "nan"))
        unit = str(run.get("tags.unit", run.run_id))
        parts = unit.split("/")  # train/controller/METHOD/GROUP/seedN
        method, group, seed = parts[2:5] if len(parts) >= 5 else ("", "", "")
        for metric in METRICS:
            for m in client.get_metric_history(run.run_id, metric):
                rows.append(
                    {
                        "unit": unit,
                        "p": p,
                        "method": method,
                        "group": group,
                        "seed": seed,
                        "metric": metric,
                        "step": m.step,
                        "value": m.value,
                    }
                )
    return pd.DataFrame(rows, columns=list(COLUMNS))


def _last(curves: pd.DataFrame) -> pd.DataFrame:
    generated = curves[curves.metric == METRICS[0]]
    return generated.sort_values("step").groupby("unit").tail(1)


def final_success(curves: pd.DataFrame) -> pd.Series:
    """Per relabel proportion: the last one-step success with generated goals (mean of units)."""
    last = _last(curves)
    if last.empty:
        return pd.Series(dtype=float)
    return last.groupby("p")["value"].mean()


def final_values(curves: pd.DataFrame) -> dict[float, list[float]]:
    """Per relabel proportion: each unit's last one-step success with generated goals."""
    last = _last(curves)
    return {float(p): list(rows["value"].astype(float)) for p, rows in last.groupby("p")}


def curves_figure(curves: pd.DataFrame, title: str, path: Path) -> Path:
    """One-step success against env steps, a line per unit (solid: generated goals)."""
    fig, ax = plt.subplots(figsize=(5.6, 3.8))
    colours = plt.get_cmap("tab10")
    # A line's label names what differs between lines: p, and method, group, seed if several.
    varying = [c for c in ("method", "group", "seed") if c in curves and curves[c].nunique() > 1]
    order = curves.sort_values(["p", *varying, "unit"]).unit.unique()
    for i, unit in enumerate(order):
        rows = curves[curves.unit == unit]
        label = ", ".join([f"p = {rows.p.iloc[0]:g}", *(str(rows[c].iloc[0]) for c in varying)])
        for metric, style in zip(METRICS, ("o-", "o:"), strict=True):
            line = rows[rows.metric == metric].sort_values("step")
            if len(line):
                ax.plot(
                    line.step,
                    100 * line.value,
                    style,
                    color=colours(i % 10),
                    ms=3,
                    label=label if metric == METRICS[0] else None,
                )
    ax.set_xlabel("env steps")
    ax.set_ylabel("one-step success (%)")
    ax.set_ylim(-3, 103)
    ax.grid(alpha=0.3)
    ax.set_title(f"{title}\nsolid: generated goals, dotted: true goals", fontsize=9)
    ax.legend(frameon=False, fontsize=8)
    return save_figure(fig, path)
