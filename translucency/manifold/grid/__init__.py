"""The continuous map (paper, Sections 4.3 and 4.4.1, Figure 3): parameters on a grid inside the hull.

For each point of an S x S grid over the samples' bounding box that lies inside the hull, the target
is the Eq. 3 image triplet; its parameters come from Eq. 5 (``interp``) and from inverse rendering,
Eq. 4 (``invert``); each is rendered with the stimuli's integrator, sample count and size, and its
``image_error`` is the cubic root distance to the target, averaged over the lightings.

Every point's result is its own small JSON file under ``MDIR/grid_points/`` (written atomically,
named by a hash of everything that determines it), so an interrupted run resumes where it stopped
and a second run computes nothing; ``grid.csv`` is rebuilt from them at the end. With a dask
scheduler address the points run on its workers (which must see the manifold and stimulus folders).

One module per job:

``context``
    :class:`RenderContext` (the stimulus set's size, sample count, geometry and scene options),
    :func:`render_context`, :func:`render_settings`, :func:`point_targets`.
``points``
    :func:`invert_at` (Eq. 4 at a point, evaluated honestly), :func:`compute_point` (one point
    by one method) and :class:`GridOps` (what they render and fit with: the real functions by
    default, :data:`GRID_OPS`; tests pass fakes through it).
``keys``
    The point files' names (``_point_key``): their format keeps existing point files valid.
``plan``
    :func:`grid_points`, :func:`plan_grid`, :func:`run_grid`, :func:`assemble_grid`,
    :func:`compute_grid`, :func:`spread_indices`, :func:`inverse_summary`.
``invert``
    :func:`invert_manifold_point` (``translucency manifold invert``) and
    :func:`recipe_at_resolution`.
"""

from __future__ import annotations

from . import context, invert, plan, points
from .context import *  # noqa: F403 (each module's __all__, listed once there)
from .invert import *  # noqa: F403
from .plan import *  # noqa: F403
from .plan import POINTS_DIR as POINTS_DIR
from .plan import spread_indices as spread_indices  # public, never in __all__ (translucency.manifold does not bind it)
from .points import *  # noqa: F403

__all__ = [*context.__all__, *points.__all__, *plan.__all__, *invert.__all__]
