"""Scenario files: the paper's virtual environment as editable text.

A scenario (YAML, or JSON, which is YAML) may start from the paper layout,
remove, place and add vehicles and obstacles, and set the start pose::

    paper: {d: 65, p: 900, kerb_gap: 50}     # optional; World.paper(d, p, ...)
    vehicle: {W: 260, L: 480, l: 335, b: 65, theta_max: 30 deg, v_max: 500}
    remove: [front_car]                      # names of existing obstacles
    place:                                   # move existing vehicles (new centre / heading)
      rear_car: {x: -1140, y: -330, heading: 2 deg}
    add:
      - {name: car3, type: vehicle, x: 700, y: -325, heading: 0}   # centre; L, W optional
      - {name: cone, type: circle, x: 100, y: -250, r: 20}
      - {name: box1, type: box, x: 0, y: -600, length: 300, width: 100, heading: 0}
      - {name: wall, type: polygon, points: [[0, -700], [900, -700], [900, -720]]}
      - {name: kerb, type: kerb, y: -550, x_min: -4000, x_max: 3000, depth: 150}
    start: {x: -1555, y: 0, heading: 0}      # rear-axle reference
    x_end: 960                               # end of road for the reference
    faults: ["SF1:dropout@2-3.5", "heading:bias=2deg"]   # sim.faults spec syntax

Lengths are numbers in mm; angles are numbers in rad or strings like
``"30 deg"`` / ``"0.5 rad"``; every number must be finite (``.inf``, ``.nan``,
``1e999`` or a 400-digit integer are refused). Without ``paper`` the world
starts empty and ``start`` is required. ``faults`` is a list of fault specs in
the one fault vocabulary of :mod:`sim.faults` (the syntax of ``--fault``); they
are injected in addition to any ``--fault`` options.

The file is untrusted input: it is parsed with ruamel's round-trip loader,
which builds only plain maps, lists and scalars (no Python objects) and keeps
line numbers; tags, anchors, aliases and nesting deeper than :data:`MAX_DEPTH`
are refused before it runs; every problem raises
:class:`sim.errors.ScenarioError` with ``file:line:col``.

:func:`read_scenario` gives the world and the faults
(:class:`LoadedScenario`); :func:`load_scenario` only the world, and refuses a
file with faults (they would be dropped silently).
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any, NoReturn

import shapely
from ruamel.yaml import YAML
from ruamel.yaml import events as yaml_events
from ruamel.yaml.error import MarkedYAMLError, YAMLError

from baliza.sim.errors import FaultSpecError, ScenarioError
from baliza.sim.faults import FaultSet
from baliza.sim.vehicle import Pose, VehicleParams
from baliza.sim.world import Obstacle, World, vehicle_polygon

MAX_BYTES = 1_000_000
MAX_OBSTACLES = 10_000
#: Deepest nesting of lists and maps (the format needs 5: the document, add, an item,
#: its points, a point).
MAX_DEPTH = 16
#: Longest plain scalar read as a number (the loader cannot convert 4300+ digit integers).
MAX_NUMBER_CHARS = 400
_NUMBERISH = re.compile(r"^[-+]?[.0-9]")
#: Fault specs per file at most.
MAX_FAULTS = 1000
_TOP_KEYS = {"paper", "vehicle", "remove", "place", "add", "start", "x_end", "faults"}
_PAPER_KEYS = {"d", "p", "kerb_gap", "kerb_depth", "start_offset", "x_end", "kerb"}
_ANGLE_RE = re.compile(r"^\s*([+-]?(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][+-]?\d+)?)\s*(deg|rad)?\s*$")
_ADD_KEYS: dict[str, set[str]] = {
    "vehicle": {"name", "type", "x", "y", "heading", "L", "W"},
    "circle": {"name", "type", "x", "y", "r"},
    "box": {"name", "type", "x", "y", "length", "width", "heading"},
    "polygon": {"name", "type", "points"},
    "kerb": {"name", "type", "y", "x_min", "x_max", "depth"},
}


class _Ctx:
    """Error reporting with positions from ruamel's line/column info."""

    def __init__(self, file: str) -> None:
        self.file = file

    def fail(self, msg: str, node: Any = None, key: Any = None) -> NoReturn:
        line = col = None
        lc = getattr(node, "lc", None)
        if lc is not None:
            try:
                if key is None:
                    line, col = lc.line, lc.col
                elif isinstance(key, int):
                    line, col = lc.item(key)
                else:
                    line, col = lc.key(key)
            except (KeyError, IndexError, TypeError, AttributeError):
                line, col = lc.line, lc.col
        raise ScenarioError(
            msg,
            file=self.file,
            line=None if line is None else line + 1,
            col=None if col is None else col + 1,
        )

    def mapping(self, node: Any, what: str, parent: Any = None, key: Any = None) -> Mapping:
        if not isinstance(node, Mapping):
            self.fail(f"{what} must be a mapping", parent if parent is not None else node, key)
        return node

    def keys(self, node: Mapping, allowed: set[str], what: str) -> None:
        for k in node:
            if k not in allowed:
                self.fail(f"unknown key {k!r} in {what} (allowed: {sorted(allowed)})", node, k)

    def number(self, node: Mapping, key: str, what: str, *, default: float | None = None,
               positive: bool = False) -> float:
        if key not in node:
            if default is None:
                self.fail(f"{what} needs {key!r}", node)
            return default
        v = node[key]
        if isinstance(v, bool) or not isinstance(v, int | float):
            self.fail(f"{what}.{key} must be a number [mm], got {_short(v)}", node, key)
        fv = _finite(v)
        if fv is None:
            self.fail(f"{what}.{key} must be a finite number, got {_short(v)}", node, key)
        if positive and fv <= 0:
            self.fail(f"{what}.{key} must be > 0", node, key)
        return fv

    def angle(self, node: Mapping, key: str, what: str, default: float = 0.0) -> float:
        if key not in node:
            return default
        v = node[key]
        if isinstance(v, bool):
            self.fail(f"{what}.{key} must be an angle", node, key)
        fv: float | None
        if isinstance(v, int | float):
            fv = _finite(v)
        elif isinstance(v, str):
            m = _ANGLE_RE.match(v)
            if m is None:
                self.fail(f"{what}.{key}: cannot read angle {_short(v)} (e.g. '30 deg')", node,
                          key)
            fv = float(m[1])
            if m[2] == "deg":
                fv = math.radians(fv)
        else:
            self.fail(f"{what}.{key} must be an angle, got {_short(v)}", node, key)
        if fv is None or not math.isfinite(fv):
            self.fail(f"{what}.{key} must be a finite angle, got {_short(v)}", node, key)
        return fv

    def name(self, node: Mapping, what: str) -> str:
        v = node.get("name")
        if not isinstance(v, str) or not v.strip():
            self.fail(f"{what} needs a non-empty string 'name'", node, "name" if "name" in node
                      else None)
        return v.strip()


def _finite(v: int | float) -> float | None:
    """``float(v)`` if that is finite (a huge integer overflows), else ``None``."""
    try:
        fv = float(v)
    except OverflowError:
        return None
    return fv if math.isfinite(fv) else None


def _short(v: Any, limit: int = 40) -> str:
    """``repr(v)``, cut for messages (a 400-digit number, a long list)."""
    try:
        text = repr(v)
    except ValueError:  # an int beyond the interpreter's digit limit for str()
        return f"an integer of more than {limit} digits"
    return text if len(text) <= limit else text[: limit - 3] + "..."


@dataclass(frozen=True)
class LoadedScenario:
    """What a scenario file describes.

    Attributes
    ----------
    world : World
    faults : tuple of str
        Fault specs (:mod:`sim.faults` syntax), validated; empty without ``faults``.
    """

    world: World
    faults: tuple[str, ...] = ()


def load_scenario(path: str | Path) -> World:
    """Load a scenario file into a :class:`World`.

    Parameters
    ----------
    path : str or Path
        YAML or JSON file (see the module docstring for the format).

    Raises
    ------
    ScenarioError
        For unreadable, oversized or invalid files, with ``file:line:col``,
        and for a file with ``faults`` (use :func:`read_scenario`, which
        returns them too).
    """
    return _world_only(read_scenario(path), str(path))


def _world_only(sc: LoadedScenario, file: str) -> World:
    if sc.faults:
        raise ScenarioError("this scenario injects faults; read it with read_scenario() to "
                            "get them (load_scenario() returns only the world)", file=file)
    return sc.world


def read_scenario(path: str | Path) -> LoadedScenario:
    """Load a scenario file: its world and its faults (see :func:`load_scenario`)."""
    p = Path(path)
    try:
        raw = p.read_bytes()
    except OSError as exc:
        raise ScenarioError(f"cannot read: {exc.strerror}", file=str(p)) from None
    if len(raw) > MAX_BYTES:
        raise ScenarioError(f"file larger than {MAX_BYTES} bytes", file=str(p))
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ScenarioError(f"not UTF-8 text: {exc.reason}", file=str(p),
                            line=raw[: exc.start].count(b"\n") + 1) from None
    return read_scenario_text(text, file=str(p))


def _refuse_tags_and_aliases(text: str, file: str) -> None:
    """Scenario files are plain data: no tags, anchors or aliases (alias bombs), and
    nesting at most :data:`MAX_DEPTH` deep (the loader recurses per level)."""
    depth = 0
    for event in YAML(typ="safe", pure=True).parse(text):
        if isinstance(event, yaml_events.CollectionStartEvent):
            depth += 1
            if depth > MAX_DEPTH:
                mark = event.start_mark
                raise ScenarioError(f"lists and maps nested more than {MAX_DEPTH} deep",
                                    file=file, line=mark.line + 1, col=mark.column + 1)
        elif isinstance(event, yaml_events.CollectionEndEvent):
            depth -= 1
        elif (isinstance(event, yaml_events.ScalarEvent) and event.style is None
              and len(event.value) > MAX_NUMBER_CHARS and _NUMBERISH.match(event.value)):
            mark = event.start_mark
            raise ScenarioError(f"a number of {len(event.value)} characters is too long "
                                f"(at most {MAX_NUMBER_CHARS})", file=file,
                                line=mark.line + 1, col=mark.column + 1)
        anchor = getattr(event, "anchor", None)
        tag = getattr(event, "tag", None)
        what = None
        if isinstance(event, yaml_events.AliasEvent) or anchor is not None:
            what = f"anchors and aliases are not allowed ('{anchor}')"
        elif tag is not None and tag != "!":
            what = f"tag '{tag.replace('tag:yaml.org,2002:', '!!')}' is not allowed"
        if what is not None:
            mark = event.start_mark
            raise ScenarioError(what, file=file, line=mark.line + 1, col=mark.column + 1)


def scenario_from_text(text: str, *, file: str = "<scenario>") -> World:
    """Build a :class:`World` from scenario text (see :func:`load_scenario`)."""
    return _world_only(read_scenario_text(text, file=file), file)


def read_scenario_text(text: str, *, file: str = "<scenario>") -> LoadedScenario:
    """The world and faults of scenario text (see :func:`read_scenario`)."""
    ctx = _Ctx(file)
    doc = _parse(text, file)
    top = ctx.mapping(doc, "the scenario")
    ctx.keys(top, _TOP_KEYS, "the scenario")

    vehicle = VehicleParams()
    if "vehicle" in top:
        vehicle = _vehicle(ctx, ctx.mapping(top["vehicle"], "vehicle", top, "vehicle"))
    world = _base_world(ctx, top, vehicle)
    if "remove" in top:
        world = _remove(ctx, top, world)
    if "place" in top:
        world = _place(ctx, top, world)
    if "add" in top:
        world = _add(ctx, top, world, vehicle)
    world = _start_and_end(ctx, top, world)
    return LoadedScenario(world, _faults(ctx, top) if "faults" in top else ())


def _parse(text: str, file: str) -> Any:
    """The YAML document of ``text`` (plain data only; not empty)."""
    reader = YAML(typ="rt")
    try:
        _refuse_tags_and_aliases(text, file)
        doc = reader.load(text)
    except MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        raise ScenarioError(
            f"YAML error: {exc.problem or exc.context}",
            file=file,
            line=None if mark is None else mark.line + 1,
            col=None if mark is None else mark.column + 1,
        ) from None
    except YAMLError as exc:
        raise ScenarioError(f"YAML error: {exc}", file=file) from None
    except ScenarioError:
        raise
    except ValueError as exc:  # pragma: no cover - the scan above refuses what raises here
        raise ScenarioError(f"YAML error: {exc}", file=file) from None
    except RecursionError:  # pragma: no cover - the depth check comes first
        raise ScenarioError(f"lists and maps nested more than {MAX_DEPTH} deep",
                            file=file) from None
    if doc is None:
        raise ScenarioError("empty scenario", file=file)
    return doc


def _base_world(ctx: _Ctx, top: Mapping, vehicle: VehicleParams) -> World:
    """The ``paper`` layout, or an empty world (which then needs a ``start``)."""
    world: World
    if "paper" in top:
        pm = ctx.mapping(top["paper"], "paper", top, "paper")
        ctx.keys(pm, _PAPER_KEYS, "paper")
        kw: dict[str, Any] = {}
        for k in ("kerb_gap", "kerb_depth", "start_offset", "x_end"):
            if k in pm:
                kw[k] = ctx.number(pm, k, "paper")
        if "kerb" in pm:
            if not isinstance(pm["kerb"], bool):
                ctx.fail("paper.kerb must be true or false", pm, "kerb")
            kw["kerb"] = pm["kerb"]
        d = ctx.number(pm, "d", "paper")
        p = ctx.number(pm, "p", "paper", positive=True)
        try:
            world = World.paper(d, p, vehicle=vehicle, **kw)
        except ValueError as exc:
            ctx.fail(str(exc), top, "paper")
    else:
        if "start" not in top:
            ctx.fail("a scenario without 'paper' needs 'start'", top)
        world = World((), Pose(0.0, 0.0, 0.0), math.inf, vehicle, None)
    return world


def _remove(ctx: _Ctx, top: Mapping, world: World) -> World:
    """``remove``: drop obstacles by name."""
    rm = top["remove"]
    if not isinstance(rm, Sequence) or isinstance(rm, str):
        ctx.fail("remove must be a list of names", top, "remove")
    for i, n in enumerate(rm):
        if not isinstance(n, str) or n not in world.names:
            ctx.fail(f"remove: no obstacle named {n!r} (have {list(world.names)})", rm, i)
        world = world.without(n)
    return world


def _place(ctx: _Ctx, top: Mapping, world: World) -> World:
    """``place``: move parked vehicles (centre x, y [mm], heading) keeping their size."""
    pl = ctx.mapping(top["place"], "place", top, "place")
    obstacles = list(world.obstacles)
    for n, spec in pl.items():
        if n not in world.names:
            ctx.fail(f"place: no obstacle named {n!r} (have {list(world.names)})", pl, n)
        sm = ctx.mapping(spec, f"place.{n}", pl, n)
        ctx.keys(sm, {"x", "y", "heading"}, f"place.{n}")
        i = world.names.index(n)
        old = obstacles[i]
        if old.kind != "vehicle":
            ctx.fail(f"place: only vehicles can be placed, {n!r} is a {old.kind}", pl, n)
        c = old.polygon.centroid
        rect = shapely.get_coordinates(shapely.minimum_rotated_rectangle(old.polygon))
        sides = sorted(float(math.dist(rect[j], rect[j + 1])) for j in range(2))
        W, L = sides
        poly = vehicle_polygon(
            ctx.number(sm, "x", f"place.{n}", default=c.x),
            ctx.number(sm, "y", f"place.{n}", default=c.y),
            ctx.angle(sm, "heading", f"place.{n}"),
            L,
            W,
        )
        obstacles[i] = Obstacle(n, poly, old.kind)
    return World(tuple(obstacles), world.start, world.x_end, world.vehicle, world.layout)


def _add(ctx: _Ctx, top: Mapping, world: World, vehicle: VehicleParams) -> World:
    """``add``: new obstacles (unique names, at most :data:`MAX_OBSTACLES` in all)."""
    add = top["add"]
    if not isinstance(add, Sequence) or isinstance(add, str):
        ctx.fail("add must be a list of obstacles", top, "add")
    if len(add) + len(world.obstacles) > MAX_OBSTACLES:
        ctx.fail(f"more than {MAX_OBSTACLES} obstacles", top, "add")
    new = []
    seen = set(world.names)
    for i, item in enumerate(add):
        m = ctx.mapping(item, f"add[{i}]", add, i)
        ob = _obstacle(ctx, m, vehicle, f"add[{i}]")
        if ob.name in seen:
            ctx.fail(f"duplicate obstacle name {ob.name!r}", m, "name")
        seen.add(ob.name)
        new.append(ob)
    return world.with_obstacles(*new)


def _start_and_end(ctx: _Ctx, top: Mapping, world: World) -> World:
    """``start`` and ``x_end``; the end of road must lie ahead of the start."""
    if "start" in top:
        sm = ctx.mapping(top["start"], "start", top, "start")
        ctx.keys(sm, {"x", "y", "heading"}, "start")
        world = world.with_start(
            Pose(
                ctx.number(sm, "x", "start"),
                ctx.number(sm, "y", "start"),
                ctx.angle(sm, "heading", "start"),
            )
        )
    if "x_end" in top:
        x_end = ctx.number(top, "x_end", "scenario")
        world = World(world.obstacles, world.start, x_end, world.vehicle, world.layout)
    if world.x_end <= world.start.x:
        ctx.fail(f"x_end ({world.x_end}) must lie ahead of the start x ({world.start.x})", top)
    return world


def _faults(ctx: _Ctx, top: Mapping) -> tuple[str, ...]:
    """``faults``: fault specs (a list of strings, or one string), each checked in place."""
    items = top["faults"]
    if isinstance(items, str):
        items = [items]
        where: Any = top
        keyed = False
    elif isinstance(items, Sequence):
        where, keyed = items, True
    else:
        ctx.fail("faults must be a list of fault specs like 'SF1:dropout@2-3'", top, "faults")
    if len(items) > MAX_FAULTS:
        ctx.fail(f"more than {MAX_FAULTS} faults", top, "faults")
    out = []
    for i, spec in enumerate(items):
        loc = (where, i) if keyed else (top, "faults")
        if not isinstance(spec, str):
            ctx.fail(f"faults[{i}] must be a fault spec string like 'SF1:dropout@2-3', got "
                     f"{_short(spec)}", *loc)
        try:
            FaultSet.parse(spec)
        except FaultSpecError as exc:
            ctx.fail(f"faults[{i}]: {exc}", *loc)
        out.append(str(spec))
    return tuple(out)


def _vehicle(ctx: _Ctx, m: Mapping) -> VehicleParams:
    names = {f.name for f in fields(VehicleParams)}
    ctx.keys(m, names, "vehicle")
    kw: dict[str, Any] = {}
    for k in m:
        if k == "theta_max":
            kw[k] = ctx.angle(m, k, "vehicle")
        elif k in ("steer_rate_max", "track") and m[k] is None:
            kw[k] = None
        else:
            kw[k] = ctx.number(m, k, "vehicle")
    try:
        return VehicleParams(**kw)
    except ValueError as exc:
        ctx.fail(str(exc), m)


def _obstacle(ctx: _Ctx, m: Mapping, vehicle: VehicleParams, what: str) -> Obstacle:
    kind = m.get("type")
    if kind not in _ADD_KEYS:
        ctx.fail(f"{what}.type must be one of {sorted(_ADD_KEYS)}, got {kind!r}", m,
                 "type" if "type" in m else None)
    ctx.keys(m, _ADD_KEYS[kind], f"{what} ({kind})")
    name = ctx.name(m, what)
    if kind == "vehicle":
        poly = vehicle_polygon(
            ctx.number(m, "x", what),
            ctx.number(m, "y", what),
            ctx.angle(m, "heading", what),
            ctx.number(m, "L", what, default=vehicle.L, positive=True),
            ctx.number(m, "W", what, default=vehicle.W, positive=True),
        )
        return Obstacle(name, poly, "vehicle")
    if kind == "circle":
        r = ctx.number(m, "r", what, positive=True)
        poly = shapely.Point(ctx.number(m, "x", what), ctx.number(m, "y", what)).buffer(
            r, quad_segs=16
        )
        return Obstacle(name, poly, "obstacle")
    if kind == "box":
        poly = vehicle_polygon(
            ctx.number(m, "x", what),
            ctx.number(m, "y", what),
            ctx.angle(m, "heading", what),
            ctx.number(m, "length", what, positive=True),
            ctx.number(m, "width", what, positive=True),
        )
        return Obstacle(name, poly, "obstacle")
    if kind == "kerb":
        y = ctx.number(m, "y", what)
        x_min = ctx.number(m, "x_min", what, default=-1e5)
        x_max = ctx.number(m, "x_max", what, default=1e5)
        depth = ctx.number(m, "depth", what, default=150.0, positive=True)
        if x_max <= x_min:
            ctx.fail(f"{what}: x_max must exceed x_min", m, "x_max" if "x_max" in m else None)
        return Obstacle(name, shapely.box(x_min, y - depth, x_max, y), "kerb")
    pts = m.get("points")
    if not isinstance(pts, Sequence) or isinstance(pts, str) or len(pts) < 3:
        ctx.fail(f"{what}.points must be a list of at least 3 [x, y] pairs", m,
                 "points" if "points" in m else None)
    coords = []
    for j, pt in enumerate(pts):
        if (
            not isinstance(pt, Sequence)
            or isinstance(pt, str)
            or len(pt) != 2
            or any(isinstance(c, bool) or not isinstance(c, int | float) for c in pt)
            or any(_finite(c) is None for c in pt)
        ):
            ctx.fail(f"{what}.points[{j}] must be a pair of finite numbers [mm]", pts, j)
        coords.append((float(pt[0]), float(pt[1])))
    poly = shapely.Polygon(coords)
    if not poly.is_valid or poly.area <= 0:
        ctx.fail(f"{what}: polygon is invalid ({shapely.is_valid_reason(poly)})", m, "points")
    return Obstacle(name, poly, "obstacle")
