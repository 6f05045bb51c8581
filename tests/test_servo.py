"""The stress-controlled wall's servo (liquefy.walls) tracking a moving sample, against the time step.

One disc between the two x walls (y walls far off): the lower wall pushes it at a constant speed v,
the upper wall holds its stress target on the servo and must follow at v. YADE's servo
(TriaxialStressController) does so only while it carries a steady force error
0.2 K v dt / (1 - wall_damping), proportional to dt; with the feed-forward of the wall's motion
(:meth:`Walls.follow` after every block, as the drained test does) the error vanishes at every step.
"""
import math

import numba
import numpy as np
import pytest

from liquefy import ContactModel, Particles, Simulation, Walls

R = 1e-3
V = 0.05          # [m/s] speed of the pushing wall
BLOCK = 200       # steps between feed-forward updates


def _disc_between_walls(rule):
    p = Particles.create(np.array([[R, 0.0]]), np.array([R]), 2660.0)
    walls = Walls.box([0.0, -10 * R], [2 * R * (1 - 1e-3), 10 * R])   # the disc overlaps each x wall by 1e-3 R
    sim = Simulation(p, walls, ContactModel(params={"friction_deg": 30.0}), damping=0.2, timestep_rule=rule)
    sim.run(1)
    sim.dt = sim.estimate_timestep()
    target = float(sim.walls.force[1] / sim.walls.areas()[1])   # the stress of the initial overlap
    sim.walls.set_stress(1, target, 10 * V)
    sim.walls.set_velocity(0, V)
    return sim, target


def _steady_error(rule, follow):
    """Relative stress error of the following wall at the ends of the blocks of the second half of
    3 ms of pushing, and the step."""
    numba.set_num_threads(1)
    sim, target = _disc_between_walls(rule)
    w = sim.walls
    errs = []
    nblocks = int(math.ceil(3e-3 / (BLOCK * sim.dt)))
    for b in range(nblocks):
        x0 = float(w.pos[1])
        sim.run(BLOCK)
        if follow:
            w.follow(1, float(w.pos[1]) - x0, BLOCK, sim.dt)
        if b >= nblocks // 2:
            errs.append(float(w.force[1] / w.areas()[1]) / target - 1.0)
    numba.set_num_threads(numba.config.NUMBA_NUM_THREADS)
    return float(np.mean(errs)), sim.dt


def test_servo_error_of_a_moving_wall_does_not_grow_with_the_time_step():
    """With the feed-forward the stress error of a wall that must keep moving is the same (nil) at
    the bound and at the per-axis step; YADE's servo alone (the control) lags in proportion to dt."""
    yade = {rule: _steady_error(rule, follow=False) for rule in ("bound", "per_axis")}
    ours = {rule: _steady_error(rule, follow=True) for rule in ("bound", "per_axis")}
    (e_b, dt_b), (e_p, dt_p) = yade["bound"], yade["per_axis"]
    assert dt_p > 1.5 * dt_b
    # the control: YADE's lag is there and scales with dt (0.2 K v dt / 0.75 of a force K delta)
    assert e_b > 1e-3
    assert e_p / e_b == pytest.approx(dt_p / dt_b, rel=0.1)
    # the feed-forward removes it at both steps
    for rule, (err, _) in ours.items():
        assert abs(err) < 0.02 * e_b, f"{rule}: error {err:.3g} against YADE's {e_b:.3g} at the bound step"


def test_follow_needs_a_stress_controlled_wall():
    w = Walls.box([0.0, 0.0], [1.0, 1.0])
    with pytest.raises(ValueError, match="velocity-controlled"):
        w.follow(0, 1e-6, 10, 1e-7)
    w.set_stress(1, 1e5, 0.1)
    with pytest.raises(ValueError, match="steps"):
        w.follow(1, 1e-6, 0, 1e-7)
    w.follow(1, 1.0, 100, 1e-3)   # 10 m/s asked: kept within max_vel
    assert w.feed[1] == pytest.approx(0.1)
    w.set_velocity(1, 0.0)
    assert w.feed[1] == 0.0
