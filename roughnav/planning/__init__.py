"""Planning: the dynamic topological map, the navigator and scripted instruments."""

from roughnav.planning.instruments import (
    GroundTruthGenerator,
    PanoramaIndex,
    RandomController,
    ScriptedController,
    directed_edges,
    sample_failing_edges,
)
from roughnav.planning.interfaces import (
    CellController,
    LandmarkGenerator,
    LocalController,
    PatchGenerator,
    StateController,
)
from roughnav.planning.navigator import (
    NAVIGATOR_PROFILES,
    ActRequest,
    EpisodeRecord,
    LandmarkZ,
    NavigatorConfig,
    Planner,
    ReachRequest,
    ReachSignal,
    navigate,
    parse_choice,
    run_lockstep,
)
from roughnav.planning.topomap import (
    CONTINUOUS_MAX_FAILURES,
    TILE_MAX_FAILURES,
    TopologicalMap,
    TopoMapExport,
)

__all__ = [
    "CellController",
    "StateController",
    "CONTINUOUS_MAX_FAILURES",
    "TILE_MAX_FAILURES",
    "ActRequest",
    "EpisodeRecord",
    "LandmarkZ",
    "NAVIGATOR_PROFILES",
    "GroundTruthGenerator",
    "LandmarkGenerator",
    "LocalController",
    "NavigatorConfig",
    "PanoramaIndex",
    "PatchGenerator",
    "Planner",
    "RandomController",
    "ReachRequest",
    "ReachSignal",
    "ScriptedController",
    "TopoMapExport",
    "TopologicalMap",
    "directed_edges",
    "navigate",
    "parse_choice",
    "run_lockstep",
    "sample_failing_edges",
]
