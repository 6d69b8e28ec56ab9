"""The study harness: study files, stage graphs, cached units, executors and tracking."""

from roughnav.pipeline.graph import Pipeline, load_pipeline
from roughnav.pipeline.runner import RunSummary, resolve_paths, run_study, unit_status
from roughnav.pipeline.schema import Study
from roughnav.pipeline.study import load_study_file, resolve_study, study_profiles
from roughnav.pipeline.units import Unit, expand, unit_counts
from roughnav.pipeline.workspace import Workspace

__all__ = [
    "Pipeline",
    "RunSummary",
    "Study",
    "Unit",
    "Workspace",
    "expand",
    "load_pipeline",
    "load_study_file",
    "resolve_paths",
    "resolve_study",
    "run_study",
    "study_profiles",
    "unit_counts",
    "unit_status",
]
