"""roughnav: a reproducibility harness for hierarchical navigation with rough 2-D maps."""

from __future__ import annotations

import os
from pathlib import Path
from typing import TYPE_CHECKING

from roughnav.learned.huge_pages import request_huge_pages

if TYPE_CHECKING:
    import pandas as pd

request_huge_pages()  # before torch's first allocation (roughnav.learned.huge_pages)

__version__ = "0.3.0"


def results(
    study: str | None = None,
    *,
    profile: str | None = None,
    workspace: str | os.PathLike[str] | None = None,
    export: str | os.PathLike[str] | None = None,
    run: str | None = None,
) -> pd.DataFrame:
    """A study's episodes as a pandas table, one row per episode (method, maze, training
    seed, distance, task, success, steps, ...).

    From the newest tracked invocation of ``study`` that ran to its end (of ``profile`` when
    given, or the invocation ``run``) in ``workspace`` (default ``$ROUGHNAV_WORKSPACE``, else
    ``./workspace``), or, with ``export``, from a report folder's exported data (a committed
    ``reports/STUDY/PROFILE``), without MLflow.
    """
    if export is not None:
        from roughnav.report.data import read_export

        return read_export(Path(export)).results
    if study is None:
        raise TypeError("results(): give a study name, or export=FOLDER")
    from roughnav.pipeline import Workspace
    from roughnav.report.tracked import results_from_mlflow
    from roughnav.tracking import tracking_uri

    uri = tracking_uri(Workspace(Path(workspace) if workspace else None).root)
    return results_from_mlflow(uri, study, run, profile)[0]
