"""A tuning invocation's report: best params, the trials, and Optuna's plots.

The plots are ``optuna.visualization.matplotlib``'s: the optimisation history, the value
against each tuned parameter (with every trial's per-seed values as grey points), and the
intermediate values (the trials' one-step success curves as reported to the pruner).
"""

from __future__ import annotations

import base64
import warnings
from pathlib import Path
from typing import Any

import pandas as pd

from roughnav.report.markdown import markdown_frame
from roughnav.report.plotting import plt, save_figure
from roughnav.storage import atomic_write_text


def trials_table(trials: list[dict[str, Any]]) -> pd.DataFrame:
    """A row per trial: number, state, each parameter, value, per-seed values, retry of."""
    rows = []
    for t in trials:
        seeds = t.get("seed_values") or {}
        rows.append(
            {
                "trial": t["number"],
                "state": t["state"],
                **t["params"],
                "value": "-" if t["value"] is None else round(t["value"], 4),
                "per-seed values": ", ".join(f"{float(v):.3f}" for v in seeds.values()) or "-",
                "retry of": "-" if t.get("retry_of") is None else t["retry_of"],
            }
        )
    return pd.DataFrame(rows)


def _numeric(values: list[Any]) -> bool:
    return all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values)


def _figure(ax: Any) -> Any:
    return ax.figure if hasattr(ax, "figure") else ax.flat[0].figure


def tuning_figures(result: Any, study: Any, out: Path) -> dict[str, Path]:
    """Optuna's history, slice (with per-seed points) and intermediate-value plots."""
    from optuna.visualization import matplotlib as ovm

    optuna_study = result.optuna_study
    name = study.name
    files: dict[str, Path] = {}
    complete = [t for t in result.trials if t["state"] == "COMPLETE"]
    if not complete:
        return files
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # optuna's matplotlib backend is "experimental"
        ax = ovm.plot_optimization_history(optuna_study)
        files["history"] = save_figure(_figure(ax), out / f"{name}-tuning-history.png")
        for key in study.tune.space:
            ax = ovm.plot_slice(optuna_study, params=[key])
            axis = ax if hasattr(ax, "scatter") else ax.flat[0]
            param = study.tune.space[key]
            xs, ys = [], []
            for t in complete:
                x = t["params"][key]
                if param.type == "categorical":  # optuna draws choices at their index
                    x = (
                        sorted(param.values).index(x)
                        if _numeric(param.values)
                        else (param.values.index(x))
                    )
                for v in (t.get("seed_values") or {}).values():
                    xs.append(x)
                    ys.append(float(v))
            seeds = axis.scatter(xs, ys, s=14, c="grey", marker="x", label="a seed's value")
            seeds.set_zorder(1)
            trials = [c for c in axis.collections if c.get_label() != "Infeasible Trial"][0]
            trials.set_label("a trial's value (mean over its seeds)")
            # Optuna's empty "Infeasible Trial" series (a search with constraints) is left out.
            axis.legend(handles=[trials, seeds], loc="lower right", fontsize=8)
            slug = key.replace(".", "-")
            files[f"slice {key}"] = save_figure(_figure(ax), out / f"{name}-tuning-{slug}.png")
        if any(t["intermediate"] for t in result.trials):
            ax = ovm.plot_intermediate_values(optuna_study)
            files["intermediate"] = save_figure(
                _figure(ax), out / f"{name}-tuning-intermediate.png"
            )
    plt.close("all")
    return files


def trials_final(
    table: pd.DataFrame, key: str = "controller.relabel_proportion"
) -> pd.Series | None:
    """Per relabel proportion, the mean value of a search's completed trials (its trials
    table, as a report exports it), or None where the search did not tune ``key``."""
    if not len(table) or key not in table or "state" not in table:
        return None
    done = table[table["state"] == "COMPLETE"]
    if not len(done):
        return None
    values = pd.to_numeric(done["value"], errors="coerce")
    return values.groupby(done[key].astype(float)).mean()


def trials_seed_values(
    table: pd.DataFrame, key: str = "controller.relabel_proportion"
) -> dict[float, list[float]] | None:
    """Per relabel proportion, every seed's value in the search's completed trials (its
    trials table's ``per-seed values``), or None where the search did not tune ``key``."""
    if not len(table) or key not in table or "per-seed values" not in table:
        return None
    done = table[table["state"] == "COMPLETE"]
    out: dict[float, list[float]] = {}
    for p, text in zip(done[key].astype(float), done["per-seed values"].astype(str), strict=True):
        out.setdefault(float(p), []).extend(float(v) for v in text.split(",") if v.strip() != "-")
    return out or None


def tuning_verdicts(result: Any, study: Any) -> list[Any]:
    """Claim relabel-50 judged from the trials: each proportion's value is the mean final
    one-step success over its trials' seeds (needs the paper's four proportions)."""
    from roughnav.report.verdicts import relabel_50

    key = "controller.relabel_proportion"
    if "relabel-50" not in study.claims or key not in study.tune.space:
        return []
    table = pd.DataFrame(
        [
            {"state": t["state"], key: t["params"].get(key), "value": t["value"]}
            for t in result.trials
        ],
        columns=["state", key, "value"],
    )
    return [relabel_50(pd.DataFrame(), trials_final(table, key))]


def write_tuning_report(result: Any, study: Any, out: Path) -> tuple[dict[str, Path], list[Any]]:
    """The trials CSV and Markdown, the plots and ``tuning.html`` under out; the files and
    the claim verdicts the trials give."""
    from roughnav.evaluation import write_table
    from roughnav.report.html import render_template, table_html

    out = Path(out)
    table = trials_table(result.trials)
    figures = tuning_figures(result, study, out)
    files: dict[str, Path] = {"csv": write_table(table, out / f"{study.name}-tuning.csv")}
    best = result.best
    found = tuning_verdicts(result, study)
    text = f"# Tuning {study.name} ({study.profile})\n\n"
    if best:
        text += f"Best: trial {best['number']}, {best['params']}, value {best['value']:.4f}.\n\n"
    text += markdown_frame(table) if len(table) else "No trials.\n"
    if found:
        from roughnav.report.verdicts import verdict_markdown

        text += "\n## Claims\n\n" + verdict_markdown(found)
    text += "".join(f"\n![{k}]({p.name})\n" for k, p in figures.items())
    files["markdown"] = atomic_write_text(out / f"{study.name}-tuning.md", text)
    files["html"] = render_template(
        "tuning.html.j2",
        out / "tuning.html",
        {
            "study": study.name,
            "profile": study.profile,
            "tune": study.tune.model_dump(mode="json"),
            "best": best,
            "storage": result.storage,
            "parent_run_id": result.parent_run_id,
            "table_html": table_html(table) if len(table) else "<p>No trials.</p>",
            "figures": {k: base64.b64encode(p.read_bytes()).decode() for k, p in figures.items()},
            "verdicts": found,
        },
    )
    files.update({f"figure {k}": p for k, p in figures.items()})
    if result.parent_run_id and result.tracking_uri:
        from roughnav.tracking import log_artifacts

        log_artifacts(result.tracking_uri, result.parent_run_id, list(files.values()), "tuning")
    return files, found


def tracked_tuning(uri: str, experiment_id: str, folder: Path) -> dict[str, Any] | None:
    """The tuning invocation of an experiment that ended last, read back from MLflow: its best
    params (tags ``best.*``), its trials table and its plots (the ``tuning/`` artifacts), or
    None. Of several processes searching side by side, the last to end saw every trial."""
    from roughnav.tracking import _client

    client = _client(uri)
    runs = client.search_runs(
        [experiment_id], "tags.role = 'tune'", order_by=["attributes.end_time DESC"]
    )
    runs = [
        r for r in runs if any(a.path == "tuning" for a in client.list_artifacts(r.info.run_id))
    ]
    if not runs:
        return None
    run = runs[0]
    local = Path(client.download_artifacts(run.info.run_id, "tuning", str(folder)))
    csv = next(local.glob("*-tuning.csv"), None)
    table = pd.read_csv(csv) if csv is not None else pd.DataFrame()
    figures = {
        p.stem.split("-tuning-", 1)[-1]: base64.b64encode(p.read_bytes()).decode()
        for p in sorted(local.glob("*-tuning-*.png"))
    }
    best = {k.removeprefix("best."): v for k, v in run.data.tags.items() if k.startswith("best.")}
    return {
        "run_id": run.info.run_id,
        "best": best,
        "best_value": run.data.metrics.get("best_value"),
        "table": table,
        "figures": figures,
    }
