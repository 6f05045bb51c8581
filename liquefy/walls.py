"""Rigid planar walls of an axis-aligned box: 4 in 2D, 6 in 3D.

Wall k lies on axis ``k // 2``; ``k % 2 == 0`` is the lower wall (its normal points along +axis,
into the sample), ``1`` the upper wall. Walls are frictionless; the wall-particle normal law is
the grain law with the wall as a flat body (each normal effect's ``wall_force`` in
``liquefy/effects/``; the generated ``wall_contact`` adds the model's dashpot with m* = m).

Each wall is either velocity-controlled (mode 0) or stress-controlled (mode 1) by the servo of
YADE's TriaxialStressController::controlExternalStress (B. Chareyre; checked against YADE's
``pkg/dem/TriaxialStressController.cpp``: translation, stressDamping = 0.25 and the 0.8 memory as below),
with one addition, a feed-forward velocity v_ff:
    translation = (F_wall - sigma_target A) / K_wall,  K_wall = sum of contact stiffnesses on it,
    |translation| <= max_vel dt,
    shift = (1 - wall_damping) translation + 0.8 shift_previous,   v_wall = v_ff + shift / dt
(wall_damping = 0.25 as in YADE); the wall moves outwards when it carries more than its target.
A (face area) is the product of the box lengths along the other axes (times 1 m in 2D).

Why the feed-forward: YADE's servo is a proportional controller per step with a leaky memory, so a
wall that must keep moving at v (a dilating sample) does so only while it carries a steady force error
    F_err = K v dt (1 - 0.8) / (1 - wall_damping) = 0.27 K v dt,
proportional to dt: with a 2.4x larger step the lateral stress of a drained test strays 2.4x further
from its target. With v_ff = v (the wall's expected motion, :meth:`Walls.follow` sets it from the
wall's mean velocity over the last block of steps) the servo only corrects the residual v - v_ff, and
the lag no longer depends on the step (the scatter of the instantaneous wall force about its target,
which the servo corrects within a few steps, still grows with it: ``benchmarks/servo_lag.py``).
v_ff = 0 (the default, and after :meth:`Walls.set_velocity`) is YADE's servo exactly.
"""
from __future__ import annotations

from dataclasses import dataclass

import math

import numba

from .numba_options import KERNEL
import numpy as np

VELOCITY, STRESS = 0, 1


@dataclass
class Walls:
    """State of the 2*dim box walls (SI units).

    pos (W,) [m] wall coordinate along its axis; vel (W,) [m/s]; mode (W,) int 0/1;
    target (W,) [Pa] stress target of stress-controlled walls; max_vel (W,) [m/s] servo cap;
    shift (W,) [m] servo memory; feed (W,) [m/s] feed-forward velocity of stress-controlled walls
    (along +axis); force (W,) [N] compressive normal force the particles exert (after the last
    step); stiffness (W,) [N/m]; contacts (W,) int.
    """

    dim: int
    pos: np.ndarray
    vel: np.ndarray
    mode: np.ndarray
    target: np.ndarray
    max_vel: np.ndarray
    shift: np.ndarray
    feed: np.ndarray
    force: np.ndarray
    stiffness: np.ndarray
    contacts: np.ndarray
    wall_damping: float = 0.25

    @classmethod
    def box(cls, lo, hi) -> "Walls":
        """Walls on the faces of the box [lo, hi] (each (dim,) [m]), all at rest, velocity mode."""
        lo = np.asarray(lo, dtype=np.float64)
        hi = np.asarray(hi, dtype=np.float64)
        dim = lo.shape[0]
        if dim not in (2, 3) or hi.shape != lo.shape:
            raise ValueError(f"box corners must both have 2 or 3 coordinates, got {lo.shape} and {hi.shape}")
        if not np.all(hi > lo):
            raise ValueError(f"box hi {hi} must exceed lo {lo} on every axis")
        w = 2 * dim
        pos = np.empty(w)
        pos[0::2] = lo
        pos[1::2] = hi
        z = np.zeros(w)
        return cls(dim, pos, z.copy(), np.zeros(w, dtype=np.int64), z.copy(), np.full(w, np.inf), z.copy(),
                   z.copy(), z.copy(), z.copy(), np.zeros(w, dtype=np.int64))

    @property
    def lo(self) -> np.ndarray:
        return self.pos[0::2].copy()

    @property
    def hi(self) -> np.ndarray:
        return self.pos[1::2].copy()

    @property
    def lengths(self) -> np.ndarray:
        """(dim,) box lengths [m]."""
        return self.pos[1::2] - self.pos[0::2]

    def volume(self) -> float:
        """Box volume [m^3] (area x 1 m in 2D)."""
        return float(np.prod(self.lengths))

    def areas(self) -> np.ndarray:
        """(W,) face areas [m^2] (length x 1 m in 2D)."""
        return face_areas(self.pos, self.dim)

    def overlaps(self, pos: np.ndarray, radius: np.ndarray):
        """Particle-wall contacts: (particle ids (K,) int64, wall index (K,) int64, overlap (K,) [m]).
        pos (N, 3) [m], radius (N,) [m]; wall w = 2 a + side lies across axis a (side 0: lower)."""
        ids, walls, overlaps = [], [], []
        for wk in range(2 * self.dim):
            a, sign = wk // 2, (1.0 if wk % 2 == 0 else -1.0)
            delta = radius - sign * (pos[:, a] - self.pos[wk])
            hit = np.nonzero(delta > 0)[0]
            ids.append(hit)
            walls.append(np.full(hit.size, wk, dtype=np.int64))
            overlaps.append(delta[hit])
        return np.concatenate(ids).astype(np.int64), np.concatenate(walls), np.concatenate(overlaps)

    def stresses(self) -> np.ndarray:
        """(dim,) mean normal stress on each axis from the wall forces [Pa], compression positive."""
        a = self.areas()
        s = self.force / a
        return 0.5 * (s[0::2] + s[1::2])

    def set_velocity(self, k: int, v: float) -> None:
        self.mode[k] = VELOCITY
        self.vel[k] = v
        self.feed[k] = 0.0

    def set_stress(self, k: int, sigma: float, max_vel: float) -> None:
        """Servo-control wall k to the stress sigma [Pa] with a velocity cap max_vel [m/s]."""
        if not (sigma >= 0 and math.isfinite(sigma)):
            raise ValueError(f"wall target stress = {sigma} must be finite and >= 0 Pa")
        if not max_vel > 0:
            raise ValueError(f"servo max_vel = {max_vel} must be > 0 m/s")
        self.mode[k] = STRESS
        self.target[k] = sigma
        self.max_vel[k] = max_vel
        self.feed[k] = float(np.clip(self.feed[k], -max_vel, max_vel))

    def follow(self, k: int, displacement: float, steps: int, dt: float, settle_steps: int = 50) -> None:
        """Update the feed-forward velocity of stress-controlled wall k from its motion over the last
        block: it moved ``displacement`` [m] (along +axis) in ``steps`` steps of ``dt`` [s].

        v_ff moves towards the block's mean velocity by the fraction min(1, steps / settle_steps): a
        block long against the servo's own settling (its 0.8 memory decays by e in 4.5 steps) gives its
        mean velocity, the velocity the wall needs, in full; a short one only part of it, so that the
        update, an integral action, stays slower than the proportional servo it feeds. |v_ff| is kept
        within the wall's max_vel. Raises ValueError if wall k is not stress-controlled."""
        if self.mode[k] != STRESS:
            raise ValueError(f"wall {k} is velocity-controlled: only a stress-controlled wall follows its motion")
        if not (steps >= 1 and dt > 0):
            raise ValueError(f"steps = {steps} must be >= 1 and dt = {dt} > 0 s")
        v = displacement / (steps * dt)
        f = self.feed[k]
        f += min(1.0, steps / settle_steps) * (v - f)
        self.feed[k] = float(np.clip(f, -self.max_vel[k], self.max_vel[k]))

    def copy(self) -> "Walls":
        return Walls(self.dim, *(np.array(getattr(self, f)) for f in
                                 ("pos", "vel", "mode", "target", "max_vel", "shift", "feed", "force",
                                  "stiffness", "contacts")), self.wall_damping)


@numba.njit(**KERNEL)
def face_areas(wpos, dim):
    w = 2 * dim
    out = np.empty(w)
    for k in range(w):
        a = k // 2
        area = 1.0
        for b in range(dim):
            if b != a:
                area *= wpos[2 * b + 1] - wpos[2 * b]
        out[k] = area
    return out


@numba.njit(**KERNEL)
def servo(wpos, wvel, mode, target, max_vel, shift, feed, force, stiff, dim, dt, wall_damping):
    """Update the velocity of stress-controlled walls (YADE TriaxialStressController plus the
    feed-forward velocity ``feed``, module docstring), in place."""
    areas = face_areas(wpos, dim)
    for k in range(2 * dim):
        if mode[k] != 1:
            continue
        # positive error: the wall carries too much and must move outwards (-normal)
        err = force[k] - target[k] * areas[k]
        if err != 0.0:
            if stiff[k] > 0.0:
                tr = err / stiff[k]
                cap = max_vel[k] * dt
                if abs(tr) > cap:
                    tr = cap if tr > 0 else -cap
            else:
                tr = max_vel[k] * dt * (1.0 if err > 0 else -1.0)
        else:
            tr = 0.0
        outward = -1.0 if k % 2 == 0 else 1.0
        shift[k] = (1.0 - wall_damping) * tr * outward + 0.8 * shift[k]
        wvel[k] = feed[k] + shift[k] / dt
