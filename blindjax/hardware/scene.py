"""A real scene, as a YAML file: what is known before the arm moves.

The real world has no scene generator. The file gives, in the robot's base frame (m, rad):

    domain: shelf                  # whose grid, lattice and planner settings the loop uses
    known:                         # the cabinet's known parts (walls, shelves): boxes
      - {center: [0.7, 0.0, 0.30], half_extents: [0.20, 0.40, 0.01]}
    unknown: {lo: [0.5, -0.4, 0.31], hi: [0.9, 0.4, 0.80]}   # the region inside the cabinet
    q_start: [0.0, -1.57, 1.57, -1.57, -1.57, 0.0]
    q_goal:  [0.4, -1.40, 1.50, -1.67, -1.57, 0.0]
    tool:                          # what the flange carries, as set on the pendant
      payload_kg: 0.0              #   (kg; optional, default: a bare flange)
      cog: [0.0, 0.0, 0.0]         #   its centre of gravity in the flange frame (m)
      tcp: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]  # the TCP in the flange frame (m, rotation vector)
    emulator_obstacles:            # dry runs only: what the emulator puts in the unknown region
      - {center: [0.6, 0.1, 0.5], half_extents: [0.05, 0.05, 0.05]}

`load_scene` validates it before anything moves: the YAML itself (a syntax error names the
file and line), joint limits of q_start / q_goal, the workspace (the backend's `RTDEConfig`
box and reach) at both, the unknown region inside the workspace, and neither configuration
colliding with a known box (the robot's collision spheres against the boxes' exact signed
distance). `tool` is what `backend=rtde`'s pre-flight compares with the controller's payload
and TCP (`blindjax.robot.tool.Tool`): the arm does not move when they differ.
"""

from __future__ import annotations

import dataclasses
import pathlib

import jax.numpy as jnp
import numpy as np
import yaml

from blindjax import resources
from blindjax.contracts import Task
from blindjax.errors import ConfigError
from blindjax.hardware.config import RTDEConfig
from blindjax.hardware.limits import PathRefused, check_path
from blindjax.robot import link_spheres, ur10e
from blindjax.robot.tool import Tool
from blindjax.world import primitives as prim
from blindjax.world.distance import distance_field

SCENE_DIR = resources.scene_dir()
FIELDS = ("domain", "known", "unknown", "q_start", "q_goal", "tool", "emulator_obstacles")


class SceneError(ValueError):
    """A scene file that is malformed or unsafe; the message names the file and the field."""


@dataclasses.dataclass(frozen=True)
class HardwareScene:
    """domain: str. known: tuple of boxes {center (3,), half_extents (3,)}. unknown_lo/hi:
    (3,) the unknown region's corners. q_start, q_goal: (6,). tool: the declared payload and
    TCP (`Tool`; a bare flange when the file has none). emulator_obstacles: boxes. source: the
    file it came from."""

    domain: str
    known: tuple
    unknown_lo: tuple
    unknown_hi: tuple
    q_start: tuple
    q_goal: tuple
    emulator_obstacles: tuple = ()
    source: str = ""
    tool: Tool = Tool()

    def known_primitives(self) -> prim.Primitives:
        if not self.known:
            return prim.empty(0)
        return prim.box(np.array([b["center"] for b in self.known]), None,
                        np.array([b["half_extents"] for b in self.known]))

    def emulator_boxes(self) -> list[dict]:
        """Every box the emulator's MuJoCo world holds: the known ones and the hidden ones."""
        return [dict(b) for b in self.known + self.emulator_obstacles]


def _vector(src, data, key, n):
    if key not in data:
        raise SceneError(f"{src}: missing '{key}'")
    arr = np.asarray(data[key], np.float64)
    if arr.shape != (n,) or not np.all(np.isfinite(arr)):
        raise SceneError(f"{src}: '{key}' must be {n} finite numbers, got {data[key]!r}")
    return tuple(float(x) for x in arr)


def _boxes(src, data, key):
    out = []
    for i, b in enumerate(data.get(key) or ()):
        if not isinstance(b, dict):
            raise SceneError(f"{src}: {key}[{i}] must be a mapping with center and half_extents")
        c = _vector(src, b, "center", 3)
        h = _vector(src, b, "half_extents", 3)
        if min(h) <= 0:
            raise SceneError(f"{src}: {key}[{i}].half_extents must be > 0, got {list(h)}")
        out.append({"center": list(c), "half_extents": list(h)})
    return tuple(out)


def parse_yaml(path, error: type[Exception] | None = None) -> dict:
    """The mapping in YAML file `path`; `error` (default SceneError) naming the file, line and
    column of a syntax error."""
    try:
        data = yaml.safe_load(pathlib.Path(path).read_text())
    except yaml.YAMLError as err:
        mark = getattr(err, "problem_mark", None)
        where = f"{path}:{mark.line + 1}:{mark.column + 1}" if mark is not None else str(path)
        problem = getattr(err, "problem", None) or str(err)
        opened = getattr(err, "context_mark", None)
        if opened is not None and getattr(err, "context", None):
            problem += f" ({err.context} at line {opened.line + 1}, column {opened.column + 1})"
        raise (error or SceneError)(f"{where}: malformed YAML: {problem}") from None
    return data or {}


def _tool(src, data) -> Tool:
    spec = data.get("tool") or {}
    if not isinstance(spec, dict):
        raise SceneError(f"{src}: 'tool' must be a mapping of payload_kg, cog and tcp")
    unknown = sorted(set(spec) - {"payload_kg", "cog", "tcp"})
    if unknown:
        raise SceneError(f"{src}: tool.{unknown[0]} is not a tool field (payload_kg, cog, tcp)")
    try:
        return Tool(**spec)
    except (ConfigError, TypeError) as err:
        raise SceneError(f"{src}: tool.{getattr(err, 'field', '')}: {err}") from None


def load_scene(path, robot=None, limits: RTDEConfig | None = None) -> HardwareScene:
    """The validated scene (module docstring) of a YAML file, of a name in `conf/scene/`, or of
    an already-parsed mapping (the runner's `scene=<name>`); SceneError otherwise."""
    robot = ur10e() if robot is None else robot
    limits = RTDEConfig() if limits is None else limits
    if isinstance(path, dict):
        src, data = str(path.get("name", "<scene mapping>")), path
    else:
        src = str(path)
        p = pathlib.Path(path)
        if not p.is_file() and (SCENE_DIR / f"{path}.yaml").is_file():
            p = SCENE_DIR / f"{path}.yaml"
        if not p.is_file():
            raise SceneError(f"scene file {src} does not exist (nor {SCENE_DIR}/{src}.yaml)")
        src = str(p)
        data = parse_yaml(p)
    if not isinstance(data, dict):
        raise SceneError(f"{src}: the scene must be a mapping")
    unknown_keys = sorted(set(data) - set(FIELDS) - {"name"})
    if unknown_keys:  # a misspelt `tool:` would otherwise declare a bare flange
        raise SceneError(f"{src}: '{unknown_keys[0]}' is not a scene field (fields: {', '.join(FIELDS)})")
    unknown = data.get("unknown") or {}
    scene = HardwareScene(
        domain=str(data.get("domain", "shelf")), known=_boxes(src, data, "known"),
        unknown_lo=_vector(src, unknown, "lo", 3), unknown_hi=_vector(src, unknown, "hi", 3),
        q_start=_vector(src, data, "q_start", 6), q_goal=_vector(src, data, "q_goal", 6),
        emulator_obstacles=_boxes(src, data, "emulator_obstacles"), source=src,
        tool=_tool(src, data))
    lo, hi = np.asarray(scene.unknown_lo), np.asarray(scene.unknown_hi)
    if not np.all(lo < hi):
        raise SceneError(f"{src}: unknown.lo {list(lo)} must be below unknown.hi {list(hi)}")
    if np.any(lo < limits.workspace_lo) or np.any(hi > limits.workspace_hi):
        raise SceneError(f"{src}: the unknown region {list(lo)}..{list(hi)} leaves the workspace "
                         f"{list(limits.workspace_lo)}..{list(limits.workspace_hi)}")
    known = scene.known_primitives()
    for name in ("q_start", "q_goal"):
        q = np.asarray(getattr(scene, name))
        try:
            check_path(robot, limits, np.stack([q, q]), scene.tool)
        except PathRefused as err:
            raise SceneError(f"{src}: {name} {list(q)} is refused: {err}") from None
        if known.n:
            spheres = np.asarray(link_spheres(robot, jnp.asarray(q, jnp.float32)))
            d = np.asarray(prim.signed_distance(known, spheres[:, :3])) - spheres[:, 3:4]
            if np.min(d) < 0:
                s, b = np.unravel_index(np.argmin(d), d.shape)
                raise SceneError(f"{src}: {name} collides with known box {b} "
                                 f"({scene.known[b]}): sphere {s} penetrates {-np.min(d):.3f} m")
    return scene


def scene_task(scene: HardwareScene, grid):
    """(Task with B = 1, unknown_offset, unknown_shape) of a scene on the domain's grid: the
    known boxes rasterized into the known occupancy (an empty partial map otherwise), the
    unknown region as whole voxels, widened to multiples of 8 (the loop's crop). Raises
    SceneError when the region leaves the grid."""

    origin, size = np.asarray(grid.origin, np.float64), float(grid.voxel_size)
    shape = np.asarray(grid.shape)
    lo = np.floor((np.asarray(scene.unknown_lo) - origin) / size + 1e-3).astype(int)  # float32 grid
    hi = np.ceil((np.asarray(scene.unknown_hi) - origin) / size - 1e-3).astype(int)
    n = -(-(hi - lo) // 8) * 8
    lo = np.minimum(lo, shape - n)
    if np.any(lo < 0) or np.any(lo + n > shape):
        raise SceneError(f"{scene.source}: the unknown region {list(scene.unknown_lo)}.."
                         f"{list(scene.unknown_hi)} leaves the {scene.domain} grid "
                         f"{origin.tolist()} + {shape.tolist()} x {size} m")
    known = np.array(prim.rasterize(grid, scene.known_primitives())) if scene.known else \
        np.zeros(grid.shape, bool)
    unknown = np.zeros(grid.shape, bool)
    unknown[lo[0]:lo[0] + n[0], lo[1]:lo[1] + n[1], lo[2]:lo[2] + n[2]] = True
    known &= ~unknown
    task = Task(known_dist=distance_field(grid, jnp.asarray(known))[None],
                unknown=jnp.asarray(unknown),
                q_start=jnp.asarray([scene.q_start], jnp.float32),
                q_goal=jnp.asarray([scene.q_goal], jnp.float32))
    return task, tuple(int(x) for x in lo), tuple(int(x) for x in n)


__all__ = ["FIELDS", "HardwareScene", "SceneError", "load_scene", "parse_yaml", "scene_task"]
