"""Bad configuration values get one clear error naming the field."""

import pytest

from sim.config import ConfigError, SimConfig, max_ants_that_fit
from sim.world import Sim


@pytest.mark.parametrize("changes, field", [
    ({"num_ants": 0}, "num_ants"),
    ({"ant_radius": -0.5}, "ant_radius"),
    ({"macguffin_size": 0.0}, "macguffin_size"),
    ({"lidar_range": float("nan")}, "lidar_range"),
    ({"num_ants": 10_000}, "num_ants"),
    ({"cube_sides": 2}, "cube_sides"),
    ({"min_barriers": 4}, "min_barriers"),
    ({"min_active_ants": 6}, "min_active_ants"),
    ({"substeps": 0}, "substeps"),
    ({"contact_pairs": 0}, "contact_pairs"),
    ({"contact_pairs": 2.5}, "contact_pairs"),
    ({"ground_friction": -1.0}, "ground_friction"),
    ({"blocking_barrier": 1.5}, "blocking_barrier"),
])
def test_bad_value_names_the_field(changes, field):
    with pytest.raises(ConfigError) as err:
        SimConfig(**changes)
    msg = str(err.value)
    assert f"SimConfig.{field} = " in msg and "invalid" in msg
    assert msg.count("\n") == 0


def test_too_many_ants_says_how_many_fit():
    fit = max_ants_that_fit(SimConfig())
    SimConfig(num_ants=fit)  # the limit itself is fine
    with pytest.raises(ConfigError, match=f"at most {fit} ants"):
        SimConfig(num_ants=fit + 1)


def test_replace_validates():
    with pytest.raises(ConfigError, match="num_cubes"):
        SimConfig().replace(num_cubes=-1)


def test_bad_world_count():
    with pytest.raises(ConfigError, match="num_worlds = 0"):
        Sim(SimConfig(), 0)
