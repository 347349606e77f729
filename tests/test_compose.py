"""The one way to compose a loop: names or settings from the registries, the domain's region."""

import pytest

from blindjax.compose import Stage, build_loop
from blindjax.contact import CPFConfig
from blindjax.loop import LoopConfig
from blindjax.planning.cmax import CMAXConfig
from blindjax.world.scenes import get_domain


def test_stages_by_name_or_with_settings_over_the_domains_grid():
    loop = build_loop("shelf", planner=Stage("cmax", CMAXConfig(cmax_delta=0.5)), backend="mjx",
                      contact="cpf", loop=LoopConfig(max_iters=3))
    dom = get_domain("shelf")
    assert loop.grid.shape == dom.grid().shape and loop.config.max_iters == 3
    assert (loop.planner.name, loop.executor.name, loop.localizer.name, loop.predictor.name) == (
        "cmax", "mjx", "cpf", "none")
    assert loop.planner.config.cmax_delta == 0.5 and loop.localizer.config == CPFConfig()
    assert (loop.offset, loop.shape) == (tuple(dom.cabinet.unknown_offset),
                                         tuple(dom.cabinet.unknown_shape))
    own = build_loop("shelf", region=((8, 8, 8), (16, 16, 16)))
    assert (own.offset, own.shape) == ((8, 8, 8), (16, 16, 16))


def test_a_bad_stage_is_refused_naming_it():
    with pytest.raises(ValueError, match="unknown planner 'rrt'"):
        build_loop("pipes", planner="rrt")
    with pytest.raises(TypeError, match="a stage is a name"):
        build_loop("pipes", contact=3)
    with pytest.raises(TypeError, match="takes a CPFConfig"):
        build_loop("pipes", contact=Stage("cpf", CMAXConfig()))
