"""How the simulation loop lands on frame times: what is left of a frame in equal steps."""

import numpy as np

from gridwaves.simulation import landing_step


def steps_to(remaining, dt):
    taken = []
    while remaining > 1e-12:
        taken.append(landing_step(dt, remaining))
        remaining -= taken[-1]
    return np.array(taken)


def test_a_frame_is_reached_in_equal_steps_no_longer_than_allowed():
    rng = np.random.default_rng(3)
    for remaining, dt in zip(rng.uniform(1e-4, 0.1, 200), rng.uniform(1e-4, 0.02, 200)):
        taken = steps_to(remaining, dt)
        assert (taken.size - 1) * dt < remaining  # one step fewer of the largest size would fall short
        assert np.allclose(taken, taken[0], rtol=1e-9) and taken.max() <= dt * (1 + 1e-9)
        assert abs(taken.sum() - remaining) < 1e-12
        if remaining > dt:  # no sliver: a cut-to-fit last step could be any length
            assert taken.min() > 0.5 * dt


def test_a_whole_number_of_steps_is_not_rounded_into_one_more():
    assert steps_to(0.01, 0.0025).size == 4
    assert steps_to(0.3, 0.1).size == 3
