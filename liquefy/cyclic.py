"""Undrained cyclic biaxial test (2D) as a constant-volume test, with stress or strain cycles.

The report (section 4.1): a disc sample prepared isotropically at p0 = 30 kPa is loaded by the
four walls moving so that the enclosed area stays constant (vertical and horizontal walls at
equal and opposite strain rates), which is the undrained condition for incompressible grains
and fluid. The excess pore pressure is inferred as u = p0 - p.

Conventions (2D, compression positive): s_v = sigma_yy (vertical, y), s_h = sigma_xx;
p = (s_v + s_h)/2, q = s_v - s_h (signed, so that stress paths show both compression and
extension), shear strain gamma = eps_v - eps_h with eps_a = (L0_a - L_a)/L0_a.

Loading: the vertical walls move at the true strain rate -d ln(L_y)/dt = +/- rate; after every
block of steps the horizontal walls are placed so that L_x L_y = A0 exactly, so the area is
constant to rounding (not to first order only).
  * stress cycles: the direction reverses when q reaches +q_amp (compression) or -q_amp;
  * strain cycles: it reverses when gamma reaches +gamma_amp or -gamma_amp. The report gives
    gamma_amp = 0.08 without a unit; we read it as 0.08 % (gamma_amp = 8e-4): with 8 % the
    first quarter cycle alone would already liquefy a 100-disc sample, while the report's
    Fig. 6c/d shows a gradual decay over many cycles. Any value can be configured.
Cycles are counted from the reversals: one cycle is 0 -> +amp -> -amp -> 0, the first reversal is at
1/4 cycle and each later one adds 1/2; between reversals the count grows with the largest progress
of the controlled quantity towards the next reversal (so noise cannot count cycles).
Blocks are shortened near a reversal so that the amplitude is overshot by at most ~1 % of it.

Initial liquefaction: the first time p <= liquefaction_ratio * p0 (default 0.05, i.e. r_u = u/p0
= 0.95, a common DEM criterion); the test then continues for ``post_cycles`` more cycles.

Rate: by default chosen from an inertial number I = rate d50 sqrt(rho/p0) = 1e-4 (quasi-static,
I < 1e-3). The report's 0.001 1/s corresponds to I ~ 4e-7 for 1.4 mm discs at 30 kPa, about
240 times slower than the default: see ``report_rate_wallclock`` in the run's meta.json for what
it would cost in wall-clock time.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
from tqdm import tqdm

from . import measure
from .errors import check_range
from .history import RunOutput

COLUMNS = ("step", "time", "cycle", "direction", "gamma", "eps_h", "eps_v", "s_h", "s_v", "p", "q", "u", "ru",
           "e", "Z", "unbalanced", "area")


@dataclass
class CyclicResult:
    mode: str
    cycles_done: float
    liquefied: bool
    cycles_to_liquefaction: float | None
    steps: int
    wallclock_s: float
    p0: float
    strain_rate: float
    outdir: str
    stopped_because: str
    history: dict = field(repr=False, default_factory=dict)


def inertial_rate(inertial_number: float, d50: float, density: float, p0: float) -> float:
    """Strain rate [1/s] giving the inertial number I = rate d sqrt(rho/p) (GDR MiDi 2004)."""
    return inertial_number / (d50 * math.sqrt(density / p0))


def _state(sim, l0, area0, p0, cycle, direction):
    s = measure.wall_stresses(sim)
    eps = (l0 - sim.walls.lengths) / l0
    p = 0.5 * (s[0] + s[1])
    return {
        "step": sim.nstep, "time": sim.time, "cycle": cycle, "direction": direction,
        "gamma": eps[1] - eps[0], "eps_h": eps[0], "eps_v": eps[1], "s_h": s[0], "s_v": s[1],
        "p": p, "q": s[1] - s[0], "u": p0 - p, "ru": (p0 - p) / p0, "e": measure.void_ratio(sim),
        "Z": measure.coordination(sim), "unbalanced": measure.unbalanced_force(sim),
        "area": float(np.prod(sim.walls.lengths)),
    }


def _move_walls(sim, direction, rate, nsteps, area0):
    """Set wall velocities so that after nsteps the height has changed by the true strain
    -direction*rate*T and the width keeps L_x L_y = area0."""
    w = sim.walls
    T = nsteps * sim.dt
    lx, ly = w.lengths
    ly_new = ly * math.exp(-direction * rate * T)
    lx_new = area0 / ly_new
    for axis, (l_old, l_new) in enumerate(((lx, lx_new), (ly, ly_new))):
        v = 0.5 * (l_new - l_old) / T
        w.set_velocity(2 * axis, -v)
        w.set_velocity(2 * axis + 1, v)


def cyclic_biaxial(sim, mode: str = "stress", q_amp: float = 10e3, gamma_amp: float = 8e-4,
                   strain_rate: float | None = None, inertial_number: float = 1e-4,
                   max_cycles: float = 50, post_cycles: float = 5, liquefaction_ratio: float = 0.05,
                   gamma_limit: float = 0.3, outdir="out/cyclic", snapshots_per_cycle: int = 4,
                   record_every: int = 200, max_block: int = 200, progress: bool = True,
                   meta: dict | None = None) -> CyclicResult:
    """Run the constant-volume cyclic biaxial test on a prepared 2D sample.

    sim: a 2D Simulation in isotropic equilibrium at p0 (its walls are taken over);
    mode: 'stress' (reverse at +/- q_amp [Pa]) or 'strain' (reverse at +/- gamma_amp [-]);
    strain_rate [1/s] of the vertical walls, or None to derive it from ``inertial_number``;
    max_cycles: stop after this many cycles if not liquefied; post_cycles: cycles to run after
    initial liquefaction; liquefaction_ratio: p/p0 below which initial liquefaction is declared;
    gamma_limit: stop if |gamma| exceeds it (flow); outdir: output folder (history.csv written
    row by row every ``record_every`` steps, snapshots at ``snapshots_per_cycle`` evenly spaced
    reversals/zero crossings, meta.json).
    """
    if sim.dim != 2:
        raise ValueError(f"cyclic_biaxial is a 2D test; the simulation is {sim.dim}D")
    if mode not in ("stress", "strain"):
        raise ValueError(f"mode = {mode!r} must be 'stress' or 'strain'")
    check_range("q_amp", q_amp, 0.0, math.inf, low_open=True, high_open=True)
    check_range("gamma_amp", gamma_amp, 0.0, 1.0, low_open=True)
    check_range("liquefaction_ratio", liquefaction_ratio, 0.0, 1.0, low_open=True, high_open=True)
    check_range("max_cycles", max_cycles, 0.0, 1e6, low_open=True)
    check_range("post_cycles", post_cycles, 0.0, 1e6)
    w = sim.walls
    l0 = w.lengths.copy()
    area0 = float(np.prod(l0))
    p0 = measure.mean_stress(sim)
    if not p0 > 0:
        raise ValueError("the sample carries no stress: prepare it isotropically before cyclic loading")
    d50 = 2.0 * float(np.median(sim.particles.radius))
    if strain_rate is None:
        check_range("inertial_number", inertial_number, 0.0, 1.0, low_open=True)
        strain_rate = inertial_rate(inertial_number, d50, sim.particles.density, p0)
    check_range("strain_rate", strain_rate, 0.0, math.inf, low_open=True, high_open=True)
    amp = q_amp if mode == "stress" else gamma_amp
    key = "q" if mode == "stress" else "gamma"
    # wall-clock that the report's 0.001 1/s would need, from the cost of a step here
    info = {"mode": mode, "q_amp": q_amp, "gamma_amp": gamma_amp, "strain_rate": strain_rate,
            "inertial_number": strain_rate * d50 * math.sqrt(sim.particles.density / p0), "p0": p0,
            "liquefaction_ratio": liquefaction_ratio, "n": sim.particles.n, "dt": sim.dt,
            "model": sim.model.to_dict(), **(meta or {})}
    out = RunOutput(outdir, COLUMNS, meta=info)
    t0 = time.perf_counter()
    direction = 1
    reversals = 0
    progress = 0.0
    cycle = 0.0
    liq_cycle = None
    stop = "max_cycles"
    last_val = _state(sim, l0, area0, p0, 0.0, direction)[key]
    rate_per_step = None
    since_record = record_every
    out.append(_state(sim, l0, area0, p0, 0.0, direction))
    out.snapshot(sim, cycle=0.0, p=p0, q=last_val if mode == "stress" else 0.0)
    snap_every = max(1, int(round(4 / max(1, snapshots_per_cycle))))  # quarter cycles between snapshots
    quarter = 0
    sign_prev = 0
    bar = tqdm(total=float(max_cycles), unit="cycle", disable=not progress, mininterval=1.0, bar_format="{l_bar}{bar}| {n:.2f}/{total} cycles [{elapsed}<{remaining}{postfix}]")
    try:
        while True:
            # block length: far from the reversal, a third of the remaining way; near it, 1 % of the
            # amplitude, so that the reversal overshoots by about 1 % at most
            if rate_per_step is None:
                block = 10
            else:
                remaining = max(amp - direction * last_val, 0.0)
                reach = 0.3 * remaining if remaining > 0.05 * amp else 0.01 * amp
                block = int(np.clip(reach / rate_per_step, 1, max_block))
            _move_walls(sim, direction, strain_rate, block, area0)
            sim.run(block)
            # close the area exactly (rounding of the wall velocities)
            lx, ly = w.lengths
            dx = area0 / ly - lx
            w.pos[0] -= 0.5 * dx
            w.pos[1] += 0.5 * dx
            since_record += block
            st = _state(sim, l0, area0, p0, cycle, direction)
            val = st[key]
            # rate of the controlled quantity per step, smoothed over blocks (noise at low p)
            r_now = max(direction * (val - last_val), 0.0) / block
            rate_per_step = max(r_now if rate_per_step is None else 0.5 * (rate_per_step + r_now), 1e-9 * amp)
            last_val = val
            # cycles from the reversals and the progress inside the current half cycle (its largest
            # value so far, so that noise cannot count cycles): the first reversal is at 1/4 cycle
            if reversals == 0:
                progress = max(progress, 0.25 * min(max(val / amp, 0.0), 1.0))
                cycle = progress
            else:
                progress = max(progress, 0.5 * min(max((amp + direction * val) / (2 * amp), 0.0), 1.0))
                cycle = 0.25 + 0.5 * (reversals - 1) + progress
            # quarter-cycle bookkeeping: zero crossings and reversals
            # a zero crossing counts once the value is 10 % of the amplitude past zero (noise band)
            sgn = sign_prev if abs(val) < 0.1 * amp else (1 if val > 0 else -1)
            if sign_prev and sgn != sign_prev:
                quarter += 1
                if quarter % snap_every == 0:
                    out.snapshot(sim, cycle=cycle, p=st["p"], q=st["q"])
            sign_prev = sgn
            if direction * val >= amp:
                direction = -direction
                reversals += 1
                progress = 0.0
                cycle = 0.25 + 0.5 * (reversals - 1)
                quarter += 1
                if quarter % snap_every == 0:
                    out.snapshot(sim, cycle=cycle, p=st["p"], q=st["q"])
                since_record = record_every  # record every reversal point
            st["cycle"] = cycle
            if since_record >= record_every:
                out.append(st)
                since_record = 0
                bar.n = min(cycle, max_cycles)
                bar.set_postfix_str(f"p={st['p'] / 1e3:.2f} kPa q={st['q'] / 1e3:.2f} kPa gamma={st['gamma']:.4f}")
            if liq_cycle is None and st["p"] <= liquefaction_ratio * p0:
                liq_cycle = cycle
                out.append(st)
                out.snapshot(sim, cycle=cycle, p=st["p"], q=st["q"], liquefaction=True)
            if liq_cycle is not None and cycle >= liq_cycle + post_cycles:
                stop = "post_cycles"
                break
            if liq_cycle is None and cycle >= max_cycles:
                stop = "max_cycles"
                break
            if abs(st["gamma"]) > gamma_limit:
                stop = "gamma_limit"
                break
    finally:
        bar.close()
        out.append(_state(sim, l0, area0, p0, cycle, direction))
        out.snapshot(sim, cycle=cycle, p=out.rows[-1]["p"], q=out.rows[-1]["q"])
        wall = time.perf_counter() - t0
        info.update(wallclock_s=wall, cycles_done=cycle, cycles_to_liquefaction=liq_cycle, stopped_because=stop,
                    report_rate_wallclock_s=wall * strain_rate / 1e-3)
        out.write_meta(info)
        out.close()
    hist = {k: out.array(k) for k in COLUMNS}
    return CyclicResult(mode, cycle, liq_cycle is not None, liq_cycle, sim.nstep, wall, p0, strain_rate,
                        str(out.outdir), stop, hist)
