"""The time-stepping loop: neighbour list -> contact laws -> walls -> damped leapfrog, in numba.

One call of ``advance`` runs many steps without returning to Python; the
:class:`~liquefy.simulation.Simulation` object orchestrates calls and owns the arrays.
The pair loop runs over particle ranges, one per thread, each adding its pair forces into a
buffer of its own (with one thread the buffer is the force array); the particle loop sums the
buffers. So there are no write races, and the result of a step depends on the thread count
only through the summation order.

The loops below are the source of the engine, not compiled here: they call ``pair_force`` and
``wall_contact``, which :mod:`liquefy.effects.generate` writes from the effect registry, and it
compiles both together into one generated module (one file per registry and effect set, so numba's cache=True
keys the compiled code by it). Use them as ``kernels(model)._pairs`` etc.
"""
from __future__ import annotations

import numba
import numpy as np

# status codes returned by advance
OK, BLOWUP_OVERLAP, BLOWUP_NONFINITE = 0, 1, 2

#: the engine loops and their extra numba options, in the order the generator writes them
LOOPS = {"_chunk": {"inline": "always"}, "_move": {"inline": "always"}, "_step": {"parallel": True},
         "_pairs": {"parallel": True}, "_particles": {"parallel": True}, "_keep_held": {}, "rebuild": {},
         "rebuild_threads": {}, "_relisted": {}, "_walls_follow": {}, "advance": {}, "advance_threads": {}}


#: the laws (sub-model names) this process has asked kernels for: see :func:`kernels`
_LAWS: set = set()


def laws_seen() -> set:
    """The laws (sorted (slot, sub-model) tuples) this process has asked kernels for (:func:`kernels`)."""
    return _LAWS


def kernels(model=None):
    """The compiled kernels of the current effect registry (a module with the loops below).

    model: a ContactModel, or None for every registered effect. While the process has run one law,
    the kernels of that law's own effects only (the main job compiles its loops in about a third of the
    time of every effect's); once it runs a second law (the loop's workers try a candidate, a study
    or a test suite goes through laws), every registered effect's, one compilation for all the laws
    to come instead of one per law. Both give the same results bit for bit
    (tests/test_engine_contacts.py), so which one runs never changes a result."""
    from .effects import kernels as _kernels

    if model is None:
        return _kernels(None)
    names = model.names()
    _LAWS.add(tuple(sorted(names.items())))
    return _kernels(names if len(_LAWS) == 1 else None)


def _chunk(c, nchunk, pj, pi, istart, pos, vel, angvel, radius, mass, fixed, lp, li, hist, dt, force, torque, touch,
           slide, fnk, fck, record, near, apart, count):
    """Contact forces and torques of the pairs of particle range c of nchunk, added into force,
    torque (N, 3) (zeroed first). Returns (largest overlap ratio delta/min(R1, R2), its pair or -1).

    The pairs are first sorted, without a branch, into those whose grains touch (or that a bond
    holds) and the others, and the contact law runs over each group. In a packing about a third of
    the neighbour pairs are apart, in no order, so a test inside the force loop is mispredicted
    every few pairs and stalls the pipeline; within a group it always goes the same way. The
    touching pairs still run row by row (pairs are sorted by i), the force and torque on i summed in
    registers over its row and added once: the same sums in the same order as one loop over all
    pairs, so the results are those of that loop bit for bit (a pair that gives no force adds zeros).
    near, apart: (M,) int32 scratch for the two groups (the range uses its own pairs' slots);
    count: (N,) int64 scratch, the touching pairs of each row.
    touch, slide, fnk (M,) and fck (M, 4) are written only when ``record`` (the last step of a call:
    no one reads them in between): touching, sliding, elastic normal force, and the contact force
    as LAMMPS GranularModel records it (Fntot, the total normal force of every slot, compression > 0,
    then the total tangential force on i), which every measurement reads.
    """
    n = radius.shape[0]
    force[:, :] = 0.0
    torque[:, :] = 0.0
    p0 = c * n // nchunk
    p1 = (c + 1) * n // nchunk
    k0 = istart[p0]
    nt = 0
    na = 0
    for i in range(p0, p1):
        n0 = nt
        for k in range(istart[i], istart[i + 1]):
            t = pair_candidate(k, i, pj[k], pos, radius, lp, li, hist)
            near[k0 + nt] = k
            apart[k0 + na] = k
            nt += t
            na += 1 - t
        count[i] = nt - n0
    om = 0.0
    km = -1
    q0 = k0
    for i0 in range(p0, p1):
        # unsigned indices: numba then emits no wrap-around test for negative ones
        i = np.uint64(i0)
        fxi = 0.0
        fyi = 0.0
        fzi = 0.0
        txi = 0.0
        tyi = 0.0
        tzi = 0.0
        for q in range(q0, q0 + count[i]):
            k = np.uint64(near[q])
            j = np.uint64(pj[k])
            fx, fy, fz, tix, tiy, tiz, tjx, tjy, tjz, ov, t, s, fnv, fnt, ftx, fty, ftz = pair_force(
                k, i, j, pos, vel, angvel, radius, mass, fixed, lp, li, hist, dt)
            if record:
                touch[k] = t
                slide[k] = s
                fnk[k] = fnv
                fck[k, 0] = fnt
                fck[k, 1] = ftx
                fck[k, 2] = fty
                fck[k, 3] = ftz
            # a pair that gives no force returns zeros: adding them needs no test
            fxi += fx
            fyi += fy
            fzi += fz
            txi += tix
            tyi += tiy
            tzi += tiz
            force[j, 0] -= fx
            force[j, 1] -= fy
            force[j, 2] -= fz
            torque[j, 0] += tjx
            torque[j, 1] += tjy
            torque[j, 2] += tjz
            # ov / rmin > om without the division (rmin > 0): it is done only for a new largest ratio
            rmin = min(radius[i], radius[j])
            if ov > om * rmin:
                om = ov / rmin
                km = k
        q0 += count[i]
        force[i, 0] += fxi
        force[i, 1] += fyi
        force[i, 2] += fzi
        torque[i, 0] += txi
        torque[i, 1] += tyi
        torque[i, 2] += tzi
    for q in range(k0, k0 + na):
        k = np.uint64(apart[q])
        # clears the history of a pair that has come apart
        pair_force(k, np.uint64(pi[k]), np.uint64(pj[k]), pos, vel, angvel, radius, mass, fixed, lp, li, hist, dt)
        if record:
            touch[k] = 0
            slide[k] = 0
            fnk[k] = 0.0
            fck[k, :] = 0.0
    return om, km


def _move(i, pos, vel, angvel, radius, mass, inertia, fixed, force, torque, wpos, dim, lp, li, gravity, damping, dt,
          pos_ref, wf, wk, wn):
    """Wall and gravity forces on particle i (its pair forces summed in force[i], torque[i]), then its
    damped leapfrog update; the wall reactions are added into wf, wk, wn (2 dim,).
    Returns the squared displacement since the last neighbour build (not finite: blown up)."""
    m = mass[i]
    r = radius[i]
    for a in range(dim):
        for side in range(2):
            w = 2 * a + side
            sign = 1.0 if side == 0 else -1.0
            fw, kw, fe = wall_contact(pos[i, a], r, m, vel[i, a], wpos[w], sign, lp, li)
            if kw > 0.0:
                force[i, a] += fw
                wf[w] += sign * fw
                wk[w] += kw
                wn[w] += 1
    for a in range(3):
        force[i, a] += m * gravity[a]
    if fixed[i]:
        for a in range(3):
            pos[i, a] += vel[i, a] * dt
    else:
        minv = 1.0 / m
        iinv = 1.0 / inertia[i]
        for a in range(3):
            acc = damped(force[i, a] * minv, vel[i, a], damping, dt)
            vel[i, a] += acc * dt
            pos[i, a] += vel[i, a] * dt
            alp = damped(torque[i, a] * iinv, angvel[i, a], damping, dt)
            angvel[i, a] += alp * dt
    d2 = 0.0
    for a in range(3):
        d = pos[i, a] - pos_ref[i, a]
        d2 += d * d
    return d2


def _step(pj, pi, istart, pos, vel, angvel, radius, mass, inertia, fixed, force, torque, lp, li, hist, dt, touch,
          slide, fnk, fck, record, near, apart, count, wpos, dim, gravity, damping, pos_ref, overlap_limit, wf, wk, wn,
          out, iout):
    """A whole step on one thread: the pair forces (:func:`_chunk` over all particles) and the
    update of every particle (:func:`_move`), in one parallel region (each region costs a launch).

    A prange over one chunk: numba's parallel pass compiles the body with no-alias array access,
    which makes it ~2.8x faster than the same plain loop. No particle moves if an overlap ratio
    exceeds overlap_limit (as on more threads, where the overlap is checked between the two passes).
    wf, wk, wn (2 dim,): wall forces, stiffness sums and contact counts (zeroed first). Writes into
    out (2,) the largest overlap ratio and squared displacement since the neighbour build, into
    iout (2,) the pair of that overlap and the first non-finite particle (-1: none).
    """
    n = radius.shape[0]
    for c in numba.prange(1):
        om, km = _chunk(0, 1, pj, pi, istart, pos, vel, angvel, radius, mass, fixed, lp, li, hist, dt, force, torque,
                        touch, slide, fnk, fck, record, near, apart, count)
        wf[:] = 0.0
        wk[:] = 0.0
        wn[:] = 0
        dmax = 0.0
        bad = -1
        for i in range(n if om <= overlap_limit else 0):
            d2 = _move(i, pos, vel, angvel, radius, mass, inertia, fixed, force, torque, wpos, dim, lp, li, gravity,
                       damping, dt, pos_ref, wf, wk, wn)
            if d2 > dmax:
                dmax = d2
            if not (d2 == d2 and d2 < 1e300) and bad < 0:
                bad = i
        # the scalars go out through arrays: numba's parfor pass would take them for reductions
        out[0] = om
        out[1] = dmax
        iout[0] = km
        iout[1] = bad


def _pairs(pj, pi, istart, pos, vel, angvel, radius, mass, fixed, lp, li, hist, dt, fbuf, tbuf, touch, slide, fnk,
           fck, record, near, apart, count, ovc, kvc):
    """Contact forces and torques of every pair on C = fbuf.shape[0] > 1 threads, summed per
    particle into fbuf, tbuf (C, N, 3).

    The particles are cut into C ranges, one per thread, and chunk c adds the forces of its pairs
    (on i and on j) into its own buffer c (:func:`_chunk`), so no two threads write to the same
    memory; :func:`_particles` sums the C buffers.
    ovc, kvc: (C,) scratch for the largest overlap ratio of each chunk and its pair.
    Returns (largest overlap ratio delta/min(R1, R2), its pair).
    """
    nchunk = fbuf.shape[0]
    for c in numba.prange(nchunk):
        om, km = _chunk(c, nchunk, pj, pi, istart, pos, vel, angvel, radius, mass, fixed, lp, li, hist, dt, fbuf[c],
                        tbuf[c], touch, slide, fnk, fck, record, near, apart, count)
        ovc[c] = om
        kvc[c] = km
    c = np.argmax(ovc)
    return ovc[c], kvc[c]


def _particles(fbuf, tbuf, pos, vel, angvel, radius, mass, inertia, fixed, force, torque, wpos, dim, lp, li, gravity,
               damping, dt, pos_ref, nchunk):
    """Total force (the per-thread pair sums fbuf, tbuf (C, N, 3) of _pairs, walls, gravity) and damped
    leapfrog update of every particle (:func:`_move`), in nchunk particle ranges.

    Returns wall forces (W,), wall stiffness sums (W,), wall contact counts (W,),
    the largest squared displacement since the last neighbour build and the first non-finite particle (-1).
    """
    n = radius.shape[0]
    nw = 2 * dim
    wf = np.zeros((nchunk, nw))
    wk = np.zeros((nchunk, nw))
    wn = np.zeros((nchunk, nw), dtype=np.int64)
    dmax = np.zeros(nchunk)
    bad = np.full(nchunk, -1, dtype=np.int64)
    nbuf = fbuf.shape[0]
    for c in numba.prange(nchunk):
        for i in range(c * n // nchunk, (c + 1) * n // nchunk):
            for a in range(3):
                fs = 0.0
                ts = 0.0
                for b in range(nbuf):
                    fs += fbuf[b, i, a]
                    ts += tbuf[b, i, a]
                force[i, a] = fs
                torque[i, a] = ts
            d2 = _move(i, pos, vel, angvel, radius, mass, inertia, fixed, force, torque, wpos, dim, lp, li, gravity,
                       damping, dt, pos_ref, wf[c], wk[c], wn[c])
            if d2 > dmax[c]:
                dmax[c] = d2
            if not (d2 == d2 and d2 < 1e300) and bad[c] < 0:
                bad[c] = i
    first_bad = -1
    for c in range(nchunk):
        if bad[c] >= 0:
            first_bad = bad[c]
            break
    return wf.sum(axis=0), wk.sum(axis=0), wn.sum(axis=0), dmax.max(), first_bad


def _keep_held(npi, npj, nistart, nhist, pi, pj, istart, hist, li):
    """The new list (npi, npj, nistart, nhist) with the pairs of the old one (pi, pj, istart, hist)
    that a cohesion effect holds (``pair_held``) put back, however far apart their grains are
    (``keep_pairs``)."""
    held = np.zeros(pi.shape[0], dtype=np.bool_)
    for k in range(pi.shape[0]):
        held[k] = pair_held(k, hist, li)
    return keep_pairs(npi, npj, nistart, nhist, pi, pj, istart, hist, held)


def _keep_held_none(npi, npj, nistart, nhist, pi, pj, istart, hist, li):
    """:func:`_keep_held` of an effect set in which no slot holds a pair: the new list as built (the
    generator writes this body in its place, so such a model compiles no ``keep_pairs``)."""
    return npi, npj, nistart, nhist


def rebuild(pos, radius, dim, skin, pi, pj, istart, hist, li):
    """New neighbour list with the history (M, H) of surviving pairs, on one thread; the pairs a
    cohesion effect holds stay in it (:func:`_keep_held`)."""
    npi, npj, nistart = build_pairs_serial(pos, radius, dim, skin)
    nhist = carry_history_serial(npi, npj, pj, istart, hist)
    return _keep_held(npi, npj, nistart, nhist, pi, pj, istart, hist, li)


def rebuild_threads(pos, radius, dim, skin, pi, pj, istart, hist, li):
    """:func:`rebuild` on numba's threads: the same list."""
    npi, npj, nistart = build_pairs(pos, radius, dim, skin)
    nhist = carry_history(npi, npj, pj, istart, hist)
    return _keep_held(npi, npj, nistart, nhist, pi, pj, istart, hist, li)


def _relisted(m, pos, pos_ref):
    """After a rebuild to M pairs: their touch, slide (M,) int8, fnk (M,), fck (M, 4) zeroed and
    near, apart (M,) int32 scratch of :func:`_chunk`; pos_ref (N, 3) set to pos (displacements
    count from this build)."""
    # element by element: an array assignment would compile a shape check with its error message
    for i in range(pos.shape[0]):
        for a in range(3):
            pos_ref[i, a] = pos[i, a]
    return (np.zeros(m, dtype=np.int8), np.zeros(m, dtype=np.int8), np.zeros(m), np.zeros((m, 4)),
            np.empty(m, dtype=np.int32), np.empty(m, dtype=np.int32))


def _walls_follow(f, k, c, wpos, wvel, wmode, wtarget, wmaxvel, wshift, wfeed, wforce, wstiff, wncont, dim, dt,
                  wall_damping):
    """The step's wall forces f, stiffness sums k and contact counts c (2 dim,) recorded into wforce,
    wstiff, wncont, the servo's new wall velocities, and the walls moved by one step."""
    for w in range(2 * dim):  # element by element: see _relisted
        wforce[w] = f[w]
        wstiff[w] = k[w]
        wncont[w] = c[w]
    servo(wpos, wvel, wmode, wtarget, wmaxvel, wshift, wfeed, wforce, wstiff, dim, dt, wall_damping)
    for w in range(2 * dim):
        wpos[w] += wvel[w] * dt


def advance(nsteps, pos, vel, angvel, radius, mass, inertia, fixed, force, torque, pos_ref,
            pi, pj, istart, hist, touch, slide, fnk, fck,
            wpos, wvel, wmode, wtarget, wmaxvel, wshift, wfeed, wforce, wstiff, wncont, wall_damping,
            dim, lp, li, gravity, damping, dt, skin, must_rebuild, overlap_limit):
    """Run up to ``nsteps`` steps on one thread. Array arguments are updated in place, except the
    neighbour list and history, which are returned because a rebuild replaces them.

    Returns (steps done, status, offending particle or pair, max overlap ratio, rebuild count,
    pi, pj, istart, hist, touch, slide, fnk, fck, must_rebuild); touch, slide, fnk, fck are those of
    the last step (of none, i.e. zero, after a rebuild if the run stops early at a blow-up); must_rebuild: the
    last step moved a particle more than half the skin, so the next call must rebuild first (a
    flag dropped here would let particles pass through each other in a loop of run(1) calls).
    status: OK, BLOWUP_OVERLAP (pair index returned), BLOWUP_NONFINITE (particle index returned).

    Each step is one :func:`_step`, a rebuild :func:`rebuild`. :func:`advance_threads` is the same
    loop on two or more threads; they are two functions rather than one with a branch on the thread
    count so that a run on one thread (every system below ``Simulation.parallel_min_particles``)
    compiles only its own loops: the threaded pair and particle loops and the parallel neighbour
    build took more than half of a first run's compilation.
    """
    n = radius.shape[0]
    half_skin2 = 0.25 * skin * skin
    lt = id_tuple(li)  # sub-model ids and history offsets as constants of the loops below
    rebuilds = 0
    worst = 0.0
    near = np.empty(pi.shape[0], dtype=np.int32)
    apart = np.empty(pi.shape[0], dtype=np.int32)
    count = np.empty(n, dtype=np.int64)
    f = np.zeros(2 * dim)
    k = np.zeros(2 * dim)
    c = np.zeros(2 * dim, dtype=np.int64)
    out = np.zeros(2)
    iout = np.zeros(2, dtype=np.int64)
    for step in range(nsteps):
        if must_rebuild:
            pi, pj, istart, hist = rebuild(pos, radius, dim, skin, pi, pj, istart, hist, lt)
            touch, slide, fnk, fck, near, apart = _relisted(pi.shape[0], pos, pos_ref)
            must_rebuild = False
            rebuilds += 1
        record = step == nsteps - 1
        _step(pj, pi, istart, pos, vel, angvel, radius, mass, inertia, fixed, force, torque, lp, lt, hist, dt,
              touch, slide, fnk, fck, record, near, apart, count, wpos, dim, gravity, damping, pos_ref, overlap_limit,
              f, k, c, out, iout)
        omax, kmax, d2max, bad = out[0], iout[0], out[1], iout[1]
        if omax > worst:
            worst = omax
        if omax > overlap_limit:
            return step, BLOWUP_OVERLAP, kmax, omax, rebuilds, pi, pj, istart, hist, touch, slide, fnk, fck, must_rebuild
        if bad >= 0:
            return step, BLOWUP_NONFINITE, bad, worst, rebuilds, pi, pj, istart, hist, touch, slide, fnk, fck, must_rebuild
        _walls_follow(f, k, c, wpos, wvel, wmode, wtarget, wmaxvel, wshift, wfeed, wforce, wstiff, wncont, dim, dt,
                      wall_damping)
        if d2max > half_skin2:
            must_rebuild = True
    return nsteps, OK, -1, worst, rebuilds, pi, pj, istart, hist, touch, slide, fnk, fck, must_rebuild


def advance_threads(nsteps, pos, vel, angvel, radius, mass, inertia, fixed, force, torque, pos_ref,
                    pi, pj, istart, hist, touch, slide, fnk, fck,
                    wpos, wvel, wmode, wtarget, wmaxvel, wshift, wfeed, wforce, wstiff, wncont, wall_damping,
                    dim, lp, li, gravity, damping, dt, skin, must_rebuild, overlap_limit, nthreads):
    """:func:`advance` on nthreads > 1 numba threads (passed in: reading it inside would stop numba
    caching this function): each step is :func:`_pairs` then :func:`_particles`. Same arguments and
    returns; the result differs from one thread's only by the order of the force sums. Its loop repeats
    :func:`advance`'s checks around another step on purpose: two functions, so that a one-thread run
    compiles no threaded code (half the first run's compilation, docs/first_run.md)."""
    n = radius.shape[0]
    # the particle loop is cut finer than the pair loop: it has no buffers, and finer chunks
    # balance the threads when one of them is slowed down by another process
    nchunk = 8 * nthreads
    fbuf = np.zeros((nthreads, n, 3))
    tbuf = np.zeros((nthreads, n, 3))
    half_skin2 = 0.25 * skin * skin
    lt = id_tuple(li)
    rebuilds = 0
    worst = 0.0
    ovc = np.zeros(nthreads)
    kvc = np.zeros(nthreads, dtype=np.int64)
    near = np.empty(pi.shape[0], dtype=np.int32)
    apart = np.empty(pi.shape[0], dtype=np.int32)
    count = np.empty(n, dtype=np.int64)
    for step in range(nsteps):
        if must_rebuild:
            pi, pj, istart, hist = rebuild_threads(pos, radius, dim, skin, pi, pj, istart, hist, lt)
            touch, slide, fnk, fck, near, apart = _relisted(pi.shape[0], pos, pos_ref)
            must_rebuild = False
            rebuilds += 1
        record = step == nsteps - 1
        omax, kmax = _pairs(pj, pi, istart, pos, vel, angvel, radius, mass, fixed, lp, lt, hist, dt, fbuf, tbuf,
                            touch, slide, fnk, fck, record, near, apart, count, ovc, kvc)
        if omax > worst:
            worst = omax
        if omax > overlap_limit:
            return step, BLOWUP_OVERLAP, kmax, omax, rebuilds, pi, pj, istart, hist, touch, slide, fnk, fck, must_rebuild
        f, k, c, d2max, bad = _particles(fbuf, tbuf, pos, vel, angvel, radius, mass, inertia, fixed, force, torque,
                                         wpos, dim, lp, lt, gravity, damping, dt, pos_ref, nchunk)
        if bad >= 0:
            return step, BLOWUP_NONFINITE, bad, worst, rebuilds, pi, pj, istart, hist, touch, slide, fnk, fck, must_rebuild
        _walls_follow(f, k, c, wpos, wvel, wmode, wtarget, wmaxvel, wshift, wfeed, wforce, wstiff, wncont, dim, dt,
                      wall_damping)
        if d2max > half_skin2:
            must_rebuild = True
    return nsteps, OK, -1, worst, rebuilds, pi, pj, istart, hist, touch, slide, fnk, fck, must_rebuild
