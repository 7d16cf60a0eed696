"""Planning maps: validation, exact growth of obstacles by the robot, the free space.

The robot turns in place about its axle midpoint, so its footprint is the disk of its
circumradius; obstacles are grown by that disk (plus an explicit clearance) so the
robot becomes a point. The disk is replaced by a regular polygon *circumscribed* about
it, so the grown obstacles contain the exact Minkowski sum (never the reverse). The
grown obstacles are united (touching and overlapping ones merge), the walls of the
bounding box grow too, and the free space is the shrunk box minus the union: a list of
polygon components (more than one when pockets of free space are enclosed).
"""

from __future__ import annotations

import json
import logging
import math
import tomllib
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np
import shapely
from shapely.geometry import Point, Polygon, box
from shapely.geometry.polygon import orient as orient_polygon

from wmr_opt.config import REQUIRED, Table, key, read_table
from wmr_opt.errors import ConfigError, GeometryError
from wmr_opt.planning.predicates import orient
from wmr_opt.planning.timing import PlanTiming, read_plan_timing

logger = logging.getLogger(__name__)

#: Sides of the regular polygon circumscribing the robot's disk.
DEFAULT_DISK_SIDES = 16

@dataclass(frozen=True)
class PlanningMap:
    """A map file's content, validated, in SI units.

    Attributes
    ----------
    bounds : tuple of float
        ``(xmin, ymin, xmax, ymax)`` of the workspace [m].
    obstacles : tuple of numpy.ndarray
        Obstacle polygons, each ``(n, 2)`` [m], as given (either orientation).
    start, goal : tuple of float
        Start and goal of the axle midpoint [m].
    robot_radius_m : float
        Circumradius of the robot's footprint about the axle midpoint [m] (0: a point).
    clearance_m : float
        Extra clearance added to the growth [m].
    speed_mps : float
        Cruise speed of the timed reference [m/s].
    start_heading_rad : float or None
        Heading of the robot at the start [rad], if given.
    max_curvature_per_m : float
        Bound on the smoothed path's curvature [1/m].
    max_accel_mps2 : float
        Peak acceleration of the start and stop ramps [m/s^2].
    max_curvature_rate_per_m2 : float
        Bound on the smoothed path's ``|d kappa / ds|`` [1/m^2].
    timing : PlanTiming or None
        The map's ``[timing]`` table (method, grid points, nominal and the limits of
        :class:`~wmr_opt.planning.topp.TimingLimits`), if given: the timing ``wmr-opt
        plan`` and a scenario's plan reference use unless they give their own.
    """

    bounds: tuple[float, float, float, float]
    obstacles: tuple[np.ndarray, ...]
    start: tuple[float, float]
    goal: tuple[float, float]
    robot_radius_m: float = 0.0
    clearance_m: float = 0.0
    speed_mps: float = 0.1
    start_heading_rad: float | None = None
    max_curvature_per_m: float = 10.0
    max_accel_mps2: float = 0.05
    name: str = ""
    max_curvature_rate_per_m2: float = 100.0
    timing: PlanTiming | None = None

    @property
    def growth_m(self) -> float:
        """Distance the obstacles and walls grow by [m]."""
        return self.robot_radius_m + self.clearance_m


@dataclass(frozen=True)
class MapKeys:
    """The keys of a map file, as declared (the ``[timing]`` table is read apart).

    Each field is a :func:`~wmr_opt.config.key`: :func:`map_from_dict` reads a map with
    :func:`~wmr_opt.config.read_table` (unknown keys, wrong types and missing required
    keys are one-line errors naming the key), and :func:`~wmr_opt.config.key_rows` gives
    the documentation rows (``docs/file_keys.md``).

    Attributes
    ----------
    bounds, obstacles, start, goal, robot_radius_m, clearance_m, speed_mps,
    start_heading_deg, max_curvature_per_m, max_accel_mps2, max_curvature_rate_per_m2,
    name, description : see their ``help``
        Each field is a :func:`~wmr_opt.config.key`; its type, unit, default and
        meaning are in its declaration and in ``docs/file_keys.md``.
    """

    bounds: tuple[float, float, float, float] = key(
        REQUIRED, "vector", length=4, unit="m",
        help="workspace [xmin, ymin, xmax, ymax] (xmin < xmax, ymin < ymax)")
    obstacles: tuple[tuple[tuple[float, float], ...], ...] = key(
        REQUIRED, "polygons", unit="m", min_count=3,
        help="obstacle polygons, each a list of [x, y] vertices (either orientation)")
    start: tuple[float, float] = key(REQUIRED, "vector", length=2, unit="m",
                                     help="start of the axle midpoint [x, y]")
    goal: tuple[float, float] = key(REQUIRED, "vector", length=2, unit="m",
                                    help="goal of the axle midpoint [x, y]")
    robot_radius_m: float = key(0.0, "number", unit="m", minimum=0.0,
                                help="circumradius of the robot's footprint about the axle "
                                     "midpoint (0: a point)")
    clearance_m: float = key(0.0, "number", unit="m", minimum=0.0,
                             help="extra clearance added to the obstacles' growth")
    speed_mps: float = key(0.1, "number", unit="m/s", minimum=0.0, exclusive=True,
                           help="cruise speed of the timed reference")
    start_heading_deg: float | None = key(None, "number", unit="deg", optional=True,
                                          help="heading of the robot at the start")
    max_curvature_per_m: float = key(10.0, "number", unit="1/m", minimum=0.0,
                                     exclusive=True,
                                     help="bound on the smoothed path's curvature")
    max_accel_mps2: float = key(0.05, "number", unit="m/s^2", minimum=0.0, exclusive=True,
                                help="peak acceleration of the start and stop ramps")
    max_curvature_rate_per_m2: float = key(
        100.0, "number", unit="1/m^2", minimum=0.0, exclusive=True,
        help="bound on the smoothed path's |d kappa / ds|")
    name: str = key("", "string", help="name of the map")
    description: str = key("", "string", help="one line about the map")


def map_from_dict(data: dict[str, Any], source: str = "map") -> PlanningMap:
    """Validate a map given as a dictionary (the content of a JSON or TOML map file).

    Parameters
    ----------
    data : dict
        The keys of :class:`MapKeys` and optionally a ``timing`` table (the keys of
        :class:`~wmr_opt.planning.timing.PlanTiming`; errors name ``timing.<key>``).
    source : str
        Name used in the message when ``data`` is not a table.

    Returns
    -------
    PlanningMap

    Raises
    ------
    ConfigError
        On a missing or unknown key or a value of the wrong type, naming the key
        (``bounds``, ``obstacles[0][1]``, ``timing.method``...).
    GeometryError
        On invalid bounds.
    """
    if not isinstance(data, dict):
        raise ConfigError(f"{source}: expected a table of keys, got {type(data).__name__}")
    table = Table(data, "")
    given = table.has("timing")
    timing_table = table.table("timing")  # known either way, for the unknown-key message
    timing = read_plan_timing(timing_table) if given else None
    keys = read_table(MapKeys, table)
    bounds = keys.bounds
    if not (bounds[0] < bounds[2] and bounds[1] < bounds[3]):
        raise GeometryError(f"bounds: expected xmin < xmax and ymin < ymax, got {bounds}")
    heading = keys.start_heading_deg
    return PlanningMap(
        bounds=bounds,
        obstacles=tuple(np.array(poly, dtype=float).reshape(-1, 2) for poly in keys.obstacles),
        start=keys.start,
        goal=keys.goal,
        robot_radius_m=keys.robot_radius_m,
        clearance_m=keys.clearance_m,
        speed_mps=keys.speed_mps,
        start_heading_rad=None if heading is None else math.radians(heading),
        max_curvature_per_m=keys.max_curvature_per_m,
        max_accel_mps2=keys.max_accel_mps2,
        name=keys.name,
        max_curvature_rate_per_m2=keys.max_curvature_rate_per_m2,
        timing=timing,
    )


def load_map(path: str | Path) -> PlanningMap:
    """Read and validate a map file (``.toml`` or ``.json``).

    Raises
    ------
    ConfigError
        If the file is missing, unparsable or has bad keys (``"<file>: <key>: expected
        ..., got ..."``).
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as err:
        raise ConfigError(f"{path}: cannot read map file ({err.strerror})") from err
    try:
        if path.suffix.lower() == ".json":
            data = json.loads(text)
        else:
            data = tomllib.loads(text)
    except (json.JSONDecodeError, tomllib.TOMLDecodeError) as err:
        raise ConfigError(f"{path}: not valid {path.suffix.lstrip('.').upper() or 'TOML'}: "
                          f"{err}") from err
    try:
        return map_from_dict(data, source=str(path))
    except ConfigError as err:
        raise ConfigError(f"{path}: {err}") from None


def _all_collinear(pts: np.ndarray) -> bool:
    """Exactly: every vertex lies on the line through the first two distinct ones."""
    a = pts[0]
    others = pts[np.any(pts != a, axis=1)]
    b = others[0]
    return bool(np.all(orient(a[0], a[1], b[0], b[1], pts[:, 0], pts[:, 1]) == 0))


def validate_polygon(points: np.ndarray, index: int,
                     bounds: tuple[float, float, float, float] | None = None) -> Polygon:
    """Check one obstacle polygon and return it as a counter-clockwise shapely polygon.

    Repeated (consecutive) and collinear vertices are tolerated; either orientation is
    accepted.

    Parameters
    ----------
    points : numpy.ndarray
        ``(n, 2)`` vertices [m]; the closing vertex may be repeated or not.
    index : int
        Index of the polygon in the map (for messages).
    bounds : tuple of float, optional
        ``(xmin, ymin, xmax, ymax)`` [m] the polygon must lie inside.

    Raises
    ------
    GeometryError
        Non-finite coordinates, fewer than 3 distinct vertices, zero area, a
        self-intersecting boundary, or a polygon outside the bounds.
    """
    pts = np.asarray(points, dtype=float)
    if pts.ndim != 2 or pts.shape[1] != 2:
        raise GeometryError(f"obstacle {index}: expected a list of [x, y] vertices")
    if not np.all(np.isfinite(pts)):
        raise GeometryError(f"obstacle {index}: non-finite coordinate")
    keep = np.ones(len(pts), dtype=bool)
    if len(pts) > 1:
        keep[1:] = np.any(pts[1:] != pts[:-1], axis=1)
    pts = pts[keep]
    if len(pts) > 1 and np.all(pts[0] == pts[-1]):
        pts = pts[:-1]
    if len(np.unique(pts, axis=0)) < 3:
        raise GeometryError(f"obstacle {index}: expected at least 3 distinct vertices, "
                            f"got {len(np.unique(pts, axis=0))}")
    if _all_collinear(pts):
        raise GeometryError(f"obstacle {index}: zero area (all vertices collinear)")
    ring = shapely.LinearRing(pts)
    if not ring.is_simple:
        raise GeometryError(f"obstacle {index}: boundary is not simple "
                            f"({shapely.is_valid_reason(Polygon(pts))})")
    poly = Polygon(pts)
    if poly.area <= 0.0:
        raise GeometryError(f"obstacle {index}: zero area")
    if not poly.is_valid:
        raise GeometryError(f"obstacle {index}: invalid polygon "
                            f"({shapely.is_valid_reason(poly)})")
    if bounds is not None and not box(*bounds).covers(poly):
        raise GeometryError(f"obstacle {index}: not inside the bounds {tuple(bounds)}")
    return orient_polygon(poly, 1.0)


def clip_to_bounds(poly: Polygon, bounds: tuple[float, float, float, float],
                   index: int) -> list[Polygon]:
    """The parts of an obstacle inside the workspace (a wall-mounted shelf is drawn across).

    Parameters
    ----------
    poly : shapely.Polygon
        A validated obstacle (counter-clockwise).
    bounds : tuple of float
        ``(xmin, ymin, xmax, ymax)`` [m].
    index : int
        Index of the obstacle in the map (for the log).

    Returns
    -------
    list of shapely.Polygon
        ``[poly]`` if it lies inside the bounds; else the counter-clockwise parts of
        positive area of its intersection with them (none if it lies outside).
    """
    workspace = box(*bounds)
    if workspace.covers(poly):
        return [poly]
    parts = [orient_polygon(g, 1.0) for g in shapely.get_parts(poly.intersection(workspace))
             if isinstance(g, Polygon) and g.area > 0.0]
    logger.info("obstacle %d crosses the bounds %s: clipped to %d part(s)", index,
                tuple(bounds), len(parts))
    return parts


def disk_polygon(radius_m: float, sides: int = DEFAULT_DISK_SIDES) -> np.ndarray:
    """Vertices of a regular polygon circumscribed about a disk.

    Parameters
    ----------
    radius_m : float
        Disk radius [m].
    sides : int
        Number of sides (>= 3). The edge normals point at angles ``2 pi k / sides``, so
        axis-aligned edges stay axis-aligned.

    Returns
    -------
    numpy.ndarray
        ``(sides, 2)`` counter-clockwise vertices [m]; each edge is tangent to the disk.
    """
    if sides < 3:
        raise ConfigError(f"disk sides: expected >= 3, got {sides}")
    ang = np.pi / sides + 2.0 * np.pi * np.arange(sides) / sides
    rv = radius_m / math.cos(math.pi / sides)
    return np.column_stack([rv * np.cos(ang), rv * np.sin(ang)])


def grow_polygon(poly: Polygon, radius_m: float, sides: int = DEFAULT_DISK_SIDES) -> Polygon:
    """Minkowski sum of a simple polygon and the circumscribed disk polygon.

    Exact for the polygonal footprint: a convex polygon gives the convex hull of the
    vertex sums; a concave one is the union of the polygon and of each edge swept by
    the footprint (the convex hull of the footprint at both ends of the edge).
    """
    if radius_m == 0.0:
        return poly
    disk = disk_polygon(radius_m, sides)
    verts = np.asarray(poly.exterior.coords)[:-1]
    if poly.convex_hull.area == poly.area:
        return shapely.convex_hull(shapely.multipoints((verts[:, None, :]
                                                        + disk[None]).reshape(-1, 2)))
    nxt = np.roll(verts, -1, axis=0)
    swept = np.concatenate([verts[:, None, :] + disk[None], nxt[:, None, :] + disk[None]],
                           axis=1)  # (n_edges, 2 * sides, 2)
    hulls = shapely.convex_hull(shapely.multipoints(swept))
    return shapely.union_all(np.concatenate([[poly], hulls]))


@dataclass(frozen=True)
class FreeSpace:
    """The free space of a grown map, for a point robot.

    Attributes
    ----------
    bounds : tuple of float
        The workspace bounds [m] as given.
    growth_m : float
        The growth applied to obstacles and walls [m].
    raw : tuple of shapely.Polygon
        Validated obstacles, counter-clockwise, clipped to the bounds (an obstacle
        crossing them may give several parts).
    grown : tuple of shapely.Polygon
        Each obstacle grown by the footprint (before union).
    blocked : shapely.Geometry
        Union of the grown obstacles.
    components : tuple of shapely.Polygon
        Connected components of the free space (closed sets), oriented with the free
        region on the left of every ring (exteriors counter-clockwise, holes clockwise).
    """

    bounds: tuple[float, float, float, float]
    growth_m: float
    raw: tuple[Polygon, ...]
    grown: tuple[Polygon, ...]
    blocked: Any
    components: tuple[Polygon, ...]
    obstacle_index: tuple[int, ...] = ()

    def obstacle_of(self, part: int) -> int:
        """Index in the map of the obstacle ``raw[part]`` was clipped from."""
        return self.obstacle_index[part] if self.obstacle_index else part

    @cached_property
    def region(self) -> Any:
        """The free space as one shapely geometry (Polygon or MultiPolygon), computed once."""
        return shapely.union_all(list(self.components)) if self.components else Polygon()

    @cached_property
    def boundary_segments(self) -> tuple[np.ndarray, Any]:
        """Edges of the free space's rings and an R-tree on them, built once.

        Returns
        -------
        segments, tree
            Array of shapely ``LineString`` edges and a ``shapely.STRtree`` on them.
        """
        rings = [np.asarray(r.coords) for p in self.components
                 for r in [p.exterior, *p.interiors]]
        if rings:
            ends = np.concatenate([np.stack([r[:-1], r[1:]], axis=1) for r in rings])
        else:
            ends = np.zeros((0, 2, 2))
        segments = shapely.linestrings(ends)
        return segments, shapely.STRtree(segments)

    def distance_to_boundary(self, points: np.ndarray) -> np.ndarray:
        """Distance of each point to the free space's boundary [m].

        Parameters
        ----------
        points : numpy.ndarray
            ``(n, 2)`` points [m].
        """
        segments, tree = self.boundary_segments
        pts = shapely.points(np.asarray(points, dtype=float).reshape(-1, 2))
        if len(segments) == 0:
            return np.full(len(pts), np.inf)
        which, seg = tree.query_nearest(pts, all_matches=False)
        out = np.full(len(pts), np.inf)
        np.minimum.at(out, which, shapely.distance(pts[which], segments[seg]))
        return out

    def component_of(self, point: tuple[float, float]) -> int:
        """Index of the free component covering ``point``, or -1."""
        p = Point(point)
        for k, comp in enumerate(self.components):
            if comp.covers(p):
                return k
        return -1

    def check_point(self, point: tuple[float, float], name: str) -> int:
        """Check that ``point`` is in the (closed) free space; return its component.

        Raises
        ------
        GeometryError
            Naming the point and the obstacle(s) whose grown shape contains it, or the
            wall band it lies in.
        """
        x, y = point
        if not (math.isfinite(x) and math.isfinite(y)):
            raise GeometryError(f"{name} {point}: non-finite coordinate")
        comp = self.component_of(point)
        if comp >= 0:
            return comp
        p = Point(point)
        hits = sorted({self.obstacle_of(i) for i, g in enumerate(self.grown) if g.covers(p)})
        raw_hits = sorted({self.obstacle_of(i) for i, g in enumerate(self.raw) if g.covers(p)})
        if raw_hits:
            raise GeometryError(f"{name} {tuple(point)} lies inside obstacle "
                                f"{', '.join(map(str, raw_hits))}")
        if hits:
            raise GeometryError(
                f"{name} {tuple(point)} lies inside grown obstacle "
                f"{', '.join(map(str, hits))} (within robot radius + clearance "
                f"{self.growth_m:g} m of it)")
        raise GeometryError(f"{name} {tuple(point)} lies outside the free bounds "
                            f"(bounds {self.bounds} shrunk by {self.growth_m:g} m)")


@dataclass(frozen=True)
class GrownObstacles:
    """The obstacles and walls of a free space grown by a margin, before any kept points.

    Attributes
    ----------
    margin_m : float
        The extra growth [m].
    grown : tuple of shapely.Polygon
        Each raw obstacle grown by the free space's growth plus the margin.
    blocked : shapely geometry or None
        Their union (``None`` when the walls leave no room).
    region : shapely geometry or None
        The walls' inner box less ``blocked`` (``None`` likewise).
    """

    margin_m: float
    grown: tuple
    blocked: Any
    region: Any


def grown_obstacles(free: FreeSpace, margin_m: float,
                    disk_sides: int = DEFAULT_DISK_SIDES) -> GrownObstacles:
    """The obstacles and walls of ``free`` grown by ``margin_m`` more (for :func:`with_margin`).

    Parameters
    ----------
    free : FreeSpace
        The original free space.
    margin_m : float
        Extra growth [m], > 0.
    disk_sides : int
        Sides of the polygon circumscribing the growth disk.

    Returns
    -------
    GrownObstacles
        What :func:`with_margin` computes before it keeps the free space near points.
    """
    growth = free.growth_m + margin_m
    grown = tuple(grow_polygon(p, growth, disk_sides) for p in free.raw)
    xmin, ymin, xmax, ymax = free.bounds
    if xmax - xmin <= 2 * growth or ymax - ymin <= 2 * growth:
        return GrownObstacles(margin_m, grown, None, None)
    inner = box(xmin + growth, ymin + growth, xmax - growth, ymax - growth)
    blocked = shapely.union_all(list(grown)) if grown else Polygon()
    region = inner.difference(blocked) if grown else inner
    return GrownObstacles(margin_m, grown, blocked, region)


def with_margin(free: FreeSpace, margin_m: float, keep_points: tuple = (),
                disk_sides: int = DEFAULT_DISK_SIDES,
                cached: GrownObstacles | None = None) -> FreeSpace:
    """The free space with obstacles and walls grown by ``margin_m`` more.

    Near each of ``keep_points`` (start, goal) the original free space is kept within
    ``2 margin_m``, so points that are free but closer than the margin to an obstacle
    stay usable.

    Parameters
    ----------
    free : FreeSpace
        The original free space.
    margin_m : float
        Extra growth [m], > 0.
    keep_points : tuple of (float, float)
        Points around which the original free space is kept.
    disk_sides : int
        Sides of the polygon circumscribing the growth disk.
    cached : GrownObstacles, optional
        ``grown_obstacles(free, margin_m, disk_sides)`` computed before (the same
        result, without growing and merging the obstacles again).
    """
    if cached is not None and cached.margin_m != margin_m:
        raise ValueError(f"with_margin: cached grown obstacles are for margin "
                         f"{cached.margin_m} m, expected {margin_m} m")
    obst = cached if cached is not None else grown_obstacles(free, margin_m, disk_sides)
    growth = free.growth_m + margin_m
    grown, blocked, region = obst.grown, obst.blocked, obst.region
    if region is None:
        return FreeSpace(free.bounds, growth, free.raw, grown, Polygon(), (),
                         free.obstacle_index)
    if keep_points:
        disks = shapely.union_all([Point(p).buffer(2 * margin_m) for p in keep_points])
        region = shapely.union_all([region, free.region.intersection(disks)])
    parts = [g for g in shapely.get_parts(region) if isinstance(g, Polygon) and g.area > 0.0]
    components = tuple(orient_polygon(shapely.normalize(p), 1.0) for p in parts)
    return FreeSpace(free.bounds, growth, free.raw, grown, blocked, components,
                     free.obstacle_index)


def build_free_space(bounds: tuple[float, float, float, float],
                     obstacles: list[np.ndarray] | tuple[np.ndarray, ...],
                     growth_m: float = 0.0, disk_sides: int = DEFAULT_DISK_SIDES) -> FreeSpace:
    """Validate obstacles, grow them and the walls, and compute the free space.

    Parameters
    ----------
    bounds : tuple of float
        ``(xmin, ymin, xmax, ymax)`` [m].
    obstacles : sequence of numpy.ndarray
        Polygons ``(n, 2)`` [m].
    growth_m : float
        Robot circumradius plus clearance [m], >= 0.
    disk_sides : int
        Sides of the polygon circumscribing the footprint disk.

    Obstacles that cross or touch the bounds are clipped to them
    (:func:`clip_to_bounds`), not rejected.

    Raises
    ------
    GeometryError
        On an invalid polygon, or when the grown walls leave no free space.
    """
    if not (math.isfinite(growth_m) and growth_m >= 0.0):
        raise GeometryError(f"growth: expected a finite distance >= 0 m, got {growth_m}")
    parts = [(i, part) for i, p in enumerate(obstacles)
             for part in clip_to_bounds(validate_polygon(p, i), bounds, i)]
    raw = tuple(part for _, part in parts)
    index = tuple(i for i, _ in parts)
    grown = tuple(grow_polygon(p, growth_m, disk_sides) for p in raw)
    xmin, ymin, xmax, ymax = bounds
    if xmax - xmin <= 2 * growth_m or ymax - ymin <= 2 * growth_m:
        raise GeometryError(f"bounds {tuple(bounds)}: narrower than twice the growth "
                            f"{growth_m:g} m; no free space")
    inner = box(xmin + growth_m, ymin + growth_m, xmax - growth_m, ymax - growth_m)
    blocked = shapely.union_all(list(grown)) if grown else Polygon()
    free = inner.difference(blocked) if grown else inner
    parts = [g for g in shapely.get_parts(free) if isinstance(g, Polygon) and g.area > 0.0]
    components = tuple(orient_polygon(shapely.normalize(p), 1.0) for p in parts)
    logger.debug("free space: %d component(s), %d obstacle(s)", len(components), len(raw))
    return FreeSpace(bounds=tuple(bounds), growth_m=growth_m, raw=raw,  # type: ignore[arg-type]
                     grown=grown, blocked=blocked, components=components,
                     obstacle_index=index if index != tuple(range(len(raw))) else ())


def free_space_of(planning_map: PlanningMap, disk_sides: int = DEFAULT_DISK_SIDES) -> FreeSpace:
    """:func:`build_free_space` for a :class:`PlanningMap`."""
    return build_free_space(planning_map.bounds, planning_map.obstacles,
                            planning_map.growth_m, disk_sides)
