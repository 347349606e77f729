"""A configured loop from the registries: the one way the entry points compose the stages.

    loop = build_loop("pipes", planner="cmax", contact=Stage("cpf", CPFConfig(particles=100)))
    m = loop.run(task_of(scenes), loop.executor.world_of(scenes), seeds)

A stage is named by its registered name (its settings the defaults), a `Stage` (name and settings
dataclass), or anything with `.name` and `.config` (the runner's `StageSpec`). Planners,
backends and localizers are built from (grid, robot, config), predictors from (domain, config),
as `blindjax.stages` registers them.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import blindjax.robot as robot_lib
from blindjax.loop import Loop, LoopConfig
from blindjax.stages import BACKENDS, LOCALIZERS, PLANNERS, PREDICTORS
from blindjax.world.scenes import get_domain


@dataclasses.dataclass(frozen=True)
class Stage:
    """A stage by name, with its settings dataclass (None: the registered defaults)."""

    name: str
    config: Any = None


def _stage(choice) -> Stage:
    if isinstance(choice, str):
        return Stage(choice)
    if not hasattr(choice, "name"):
        raise TypeError(f"a stage is a name, a Stage or has .name and .config; got {choice!r}")
    return Stage(choice.name, getattr(choice, "config", None))


def build_loop(domain: str, *, planner="chs", backend="geometric", contact="oracle",
               predictor="none", loop: LoopConfig | None = None, robot=None, region=None,
               mesh=None) -> Loop:
    """The loop of one domain's grid with the named stages.

    loop: its settings (None: the defaults). robot: default the UR10e. region: (offset, shape)
    of the unknown region (default: the domain's cabinet; a real scene brings its own). mesh:
    split each batch's scenes across its devices (`blindjax.loop.scene_mesh`).
    """
    dom = get_domain(domain)
    grid = dom.grid()
    robot = robot_lib.ur10e() if robot is None else robot
    offset, shape = region if region is not None else (dom.cabinet.unknown_offset,
                                                       dom.cabinet.unknown_shape)

    def make(registry, choice, *args):
        s = _stage(choice)
        return registry.make(s.name, *args, config=s.config)

    return Loop(grid, robot, loop or LoopConfig(), offset, shape,
                planner=make(PLANNERS, planner, grid, robot),
                executor=make(BACKENDS, backend, grid, robot),
                localizer=make(LOCALIZERS, contact, grid, robot),
                predictor=make(PREDICTORS, predictor, domain), mesh=mesh)


__all__ = ["Stage", "build_loop"]
