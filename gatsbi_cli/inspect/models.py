"""``plan_viewpoints``: the plan of the chosen model, the covering model
(:mod:`gatsbi_cli.inspect.cover`, the default) or the paper's (:func:`plan_paper`).

Kept apart from both so that neither model module imports the other's (no import circle).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

from gatsbi_cli.inspect.plan import Plan, _name_of, plan_paper
from gatsbi_cli.inspect.view import ViewConfig
from gatsbi_cli.sitemap import SiteMap


def plan_viewpoints(
    sm: SiteMap,
    cfg: ViewConfig,
    name: str | None = None,
    progress: Callable[[str], None] | None = None,
) -> Plan:
    """The plan of ``cfg.model``: the covering model (:func:`gatsbi_cli.inspect.cover.plan_cover`)
    or the paper's one set per bridge cluster (:func:`gatsbi_cli.inspect.plan.plan_paper`).

    Parameters
    ----------
    sm, name, progress
        As for :func:`~gatsbi_cli.inspect.plan.plan_paper`.
    cfg : ViewConfig
        The View model; ``cfg.model`` picks the planner, a ``cfg.gsd`` sets the far end of
        the distance band.

    Returns
    -------
    Plan
        Either model's plan; the sidecar's ``model`` says which.

    Raises
    ------
    PlanError
        The map is not segmented or nothing can be inspected.
    """
    if cfg.gsd is not None:
        cfg = dataclasses.replace(cfg, view_max=cfg.far)
    if cfg.model == "cover":
        from gatsbi_cli.inspect.cover import plan_cover

        if progress is not None:
            progress("covering model: exposed faces, camera footprints, set cover")
        return plan_cover(sm, cfg, name or _name_of(sm))
    from gatsbi_cli.inspect.inspected import mark_inspected_voxels

    return plan_paper(mark_inspected_voxels(sm, cfg), cfg, name, progress)
