"""Writes the contact kernels from the effect registry as Python source, and imports them.

For every row of the slot table (:data:`liquefy.effects.base.SLOT_TABLE`) the pair kernel holds
an if/elif chain over the registered sub-models' integer ids, each branch making the row's call of
that module's inline numba function (its parameter offset written in as a constant) and adding its
result where the row says: into the total normal force, the tangential force or a moment; "none"
does nothing. No slot has a call site of its own here: a new row gives a new chain. Below the dispatch the generator copies the engine loops
of :mod:`liquefy.engine`, so that one file holds everything the dispatch is compiled into.

Why a generated file rather than closures or function tuples: numba's ``cache=True`` keys its
cache by the source file of a function, and it cannot cache closures over dispatchers. The file
is named by a hash of the registry and of the sources of every module compiled into it, so a new
effect or an edited one gives a new file (and a fresh compilation) while an unchanged registry
loads yesterday's machine code. A simulation's file holds only its model's effects
(``kernels(names)``): a branch for every registered sub-model would be compiled into every loop
(the engine loops of the main job compiled in half the time without them), and the effect set is
in the source, hence in the hash. Files go to ``$LIQUEFY_KERNEL_DIR``, else to ``kernels`` in the
user's cache folder (:func:`liquefy.cache_folder.user_cache`, e.g. ``~/.cache/liquefy/kernels``),
where they and numba's cache of them survive a reinstall. Before a file is
imported its content is checked against the source it must hold (SHA-256); one that differs is
written anew with a message, so an edited or planted file never runs.
"""
from __future__ import annotations

import hashlib
import importlib.util
import inspect
import os
import sys
from pathlib import Path
from types import ModuleType

from ..cache_folder import user_cache
from . import coefficient_offsets, ids, li_hist, li_id, n_li, registry
from .base import SLOT_TABLE, SLOTS, Slot

_loaded: dict[str, ModuleType] = {}  # by hash
_by_version: dict[tuple, ModuleType] = {}  # by (registry version, names): saves hashing at every run

# modules whose code the generated file compiles in: a change to any of them must give a new file
_DEPENDENCIES = ("liquefy.engine", "liquefy.effects.geometry", "liquefy.effects.base", "liquefy.integrate",
                 "liquefy.neighbours", "liquefy.walls", "liquefy.numba_options", __name__)


def _alias(slot: str, name: str) -> str:
    return f"_{slot}_{name}"


class _Writer:
    """Lines of source, and the effects they compile in: ``only`` a set of (slot, name), None for
    every registered one."""

    def __init__(self, only: frozenset | None = None):
        self.lines: list[str] = []
        self.only = only

    def has(self, slot: str, name: str) -> bool:
        return self.only is None or (slot, name) in self.only

    def __call__(self, text: str = "", indent: int = 0) -> None:
        for line in text.split("\n"):
            self.lines.append(("    " * indent + line) if line else "")


def _h(slot: str) -> str:
    """The expression of the slot's first history column (a constant of the id tuple)."""
    return f"li[{li_hist(SLOTS.index(slot))}]"


def _call(row: Slot, e, template: str, o: int) -> str:
    """A row's call template for sub-model e, with its module, coefficient offset and history column."""
    return f"{_alias(row.name, e.name)}.{template.format(o=o, h=_h(row.name))}"


def _dispatch(w: _Writer, row: Slot, indent: int, body) -> None:
    """The sub-models of a slot, each behind its id test; body(effect, offset) -> source of its branch
    (None: nothing to do). A required slot's last sub-model is the else branch, so the variables the
    branches assign are always defined (numba needs that); one sub-model: no test. "none" does nothing."""
    s = SLOTS.index(row.name)
    offsets = coefficient_offsets()
    branches = [(i, e, body(e, offsets[(row.name, e.name)])) for i, e in enumerate(registry()[row.name].values())
                if not e.is_none and w.has(row.name, e.name)]
    branches = [(i, e, code) for i, e, code in branches if code is not None]
    if row.required and len(branches) == 1:
        w(branches[0][2], indent)
        return
    for n, (i, e, code) in enumerate(branches):
        if row.required and n == len(branches) - 1:
            w("else:", indent)
        else:
            w(f"{'if' if n == 0 else 'elif'} li[{li_id(s)}] == {i}:", indent)
        w(code, indent + 1)


def _clear_history(w: _Writer, indent: int) -> None:
    """Zero the history of every active effect of the pair k (the contact has opened)."""
    for row in SLOT_TABLE:
        _dispatch(w, row, indent, lambda e, o, row=row: None if e.history == 0 else "\n".join(
            f"hist[k, {_h(row.name)} + {c}] = 0.0" for c in range(e.history)))


def _kernel_order() -> list[Slot]:
    """The rows in the order the pair kernel runs them: by stage, then table order."""
    return sorted(SLOT_TABLE, key=lambda r: (r.stage, SLOT_TABLE.index(r)))


#: the pair kernel's variables each kind of row adds into: Fntot; the tangential force on i
_TARGETS = {"normal": ("fntot",), "shear": ("ftx", "fty", "ftz")}
_ZEROS = "0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0, 0, 0.0, 0.0, 0.0, 0.0, 0.0"


def _pair_row(w: _Writer, row: Slot, assigned: set) -> None:
    """The call of one row in the pair kernel, and how its result combines into the contact."""
    w(f"# {row.name}: {row.meaning}", 1)
    if not row.required:
        w("\n".join(f"{r} = {d}" for r, d in zip(row.results, row.result_defaults())), 1)
    targets = _TARGETS.get(row.combine, ())
    if targets and targets[0] not in assigned and not row.required:
        w("\n".join(f"{t} = 0.0" for t in targets), 1)
        assigned.update(targets)
    # the first (required) contributor assigns: the sum then rounds as it did before any addition
    op = "+=" if targets and targets[0] in assigned else "="

    def body(e, o):
        code = f"{', '.join(row.results)} = {_call(row, e, row.call, o)}"
        if targets:
            code += "\n" + "\n".join(f"{t} {op} {r}" for t, r in zip(targets, row.results))
        elif row.combine == "moment":
            code += "\n" + "\n".join(f"ti{a} -= {r}\ntj{a} += {r}" for a, r in zip("xyz", row.results))
        if row.guard:
            code = f"if {row.guard}:\n" + "\n".join("    " + line for line in code.split("\n"))
        return code

    _dispatch(w, row, 1, body)
    assigned.update(targets)
    if row.holds:
        # a pair held apart (a bond) whose holding state has just ended: the contact opens here
        w(f"if holds and not {row.results[0]} and g.delta <= 0.0:", 1)
        _clear_history(w, 2)
        w(f"return {_ZEROS}", 2)


def effect_set(names: dict | None = None) -> frozenset | None:
    """The effects a kernel module compiles in: {(slot, name)} of a model's sub-models ("none" left
    out), from names {slot: sub-model} (a slot not named takes its row's default); None: every
    registered effect. ValueError naming an unknown slot or sub-model."""
    if names is None:
        return None
    from . import get, slot_row

    unknown = [slot for slot in names if slot not in SLOTS]
    if unknown:
        raise ValueError(f"names: unknown slot(s) {unknown}; slots are {list(SLOTS)}")
    chosen = {slot: names.get(slot, slot_row(slot).default) for slot in SLOTS}
    return frozenset((slot, name) for slot, name in chosen.items() if not get(slot, name).is_none)


def kernel_source(only: frozenset | None = None) -> str:
    """The Python source of the kernel module for the current registry.

    only: the effects compiled in (:func:`effect_set`), None for every registered one. Ids and
    coefficient offsets are the registry's either way, so a model's lp and li are the same for both;
    a module of a model's effects has no branch for another sub-model, which numba would otherwise
    compile into every loop (half the first run's compilation of the main job)."""
    from .. import engine

    reg = registry()
    w = _Writer(only)
    w('"""Contact kernels generated by liquefy.effects.generate from the effect registry: do not edit.')
    w("")
    w("Ids: " + "; ".join(f"{slot}: " + ", ".join(f"{n}={i}" for n, i in m.items()) for slot, m in ids().items()))
    w("Effects compiled in: " + ("every registered one" if only is None else ", ".join(
        f"{slot} {name}" for slot, name in sorted(only, key=lambda sn: SLOTS.index(sn[0])))))
    w('"""')
    w("import math\n\nimport numba\nimport numpy as np\n")
    w("from liquefy.numba_options import KERNEL")
    w("from liquefy.effects.geometry import contact, reduced_mass, separation")
    w("from liquefy.integrate import damped")
    w("from liquefy.neighbours import build_pairs, build_pairs_serial, carry_history, carry_history_serial, keep_pairs")
    w("from liquefy.walls import servo")
    for slot, models in reg.items():
        for name, e in models.items():
            if not e.is_none and w.has(slot, name):
                w(f"import {e.module.__name__} as {_alias(slot, name)}")
    w("\nOK, BLOWUP_OVERLAP, BLOWUP_NONFINITE = " + f"{engine.OK}, {engine.BLOWUP_OVERLAP}, {engine.BLOWUP_NONFINITE}")
    w("\n")
    # ---------------------------------------------------------------- the id vector as a tuple
    w("@numba.njit(**KERNEL)")
    w("def id_tuple(li):")
    w('"""li (n_li,) as a tuple: the loops then test ids held in registers, not loaded from memory."""', 1)
    w("return (" + ", ".join(f"li[{c}]" for c in range(n_li())) + ",)", 1)
    w("\n")
    # ---------------------------------------------------------------- contact test
    w('@numba.njit(**KERNEL, inline="always")')
    w("def pair_held(k, hist, li):")
    w('''"""True where a slot holds the pair k together, touching or not (a bond): the pair then
stays in the neighbour list however far apart its grains are pulled."""
holds = False''', 1)
    for row in SLOT_TABLE:
        if row.holds:
            _dispatch(w, row, 1, lambda e, o, row=row: f"holds = holds or {_call(row, e, row.holds, o)}")
    w("return holds", 1)
    w("\n")
    w('@numba.njit(**KERNEL, inline="always")')
    w("def pair_candidate(k, i, j, pos, radius, lp, li, hist):")
    w('''"""True where pair_force of the pair k = (i, j) may give a force: the surfaces touch, or a
slot holds them together; False where it only clears the pair's history."""
dx, dy, dz, d2 = separation(pos, i, j)
rs = radius[i] + radius[j]
return (d2 < rs * rs) | pair_held(k, hist, li)''', 1)
    w("\n")
    # ---------------------------------------------------------------- pair kernel
    w('@numba.njit(**KERNEL, inline="always")')
    w("def pair_force(k, i, j, pos, vel, angvel, radius, mass, fixed, lp, li, hist, dt):")
    w('''"""Force on particle i and torques on i and j from their contact; updates hist[k] (M, H).

Returns (fx, fy, fz, tix, tiy, tiz, tjx, tjy, tjz, overlap delta [m], touching 0/1, sliding 0/1,
elastic normal force fn [N], total normal force Fntot [N] (compression > 0: the sum of every slot
that adds to the normal force), total tangential force on i (3) [N]); the force on i is
-Fntot n + Ft. The caller divides delta by min(R1, R2) only for a new largest overlap ratio (one
division per pair and step fewer).
"""
dim = lp[0]
ri = radius[i]
rj = radius[j]
dx, dy, dz, d2 = separation(pos, i, j)
rs = ri + rj
holds = pair_held(k, hist, li)''', 1)
    w("if d2 >= rs * rs and not holds:", 1)
    _clear_history(w, 2)
    w(f"return {_ZEROS}", 2)
    w("g = contact(i, j, dx, dy, dz, d2, ri, rj, vel, angvel, dim, dt)", 1)
    order = _kernel_order()
    assigned: set = set()
    for row in order:
        if row.combine != "moment":
            _pair_row(w, row, assigned)
    for row in order:
        if row.on_slide:
            w(f"if sliding and {row.results[0]}:", 1)
            before = len(w.lines)
            _dispatch(w, row, 2, lambda e, o, row=row: _call(row, e, row.on_slide, o))
            if len(w.lines) == before:
                w("pass", 2)
    w('''# force on i: the normal force pushes i away from j (-n), plus the tangential force
fx = -fntot * g.nx + ftx
fy = -fntot * g.ny + fty
fz = -fntot * g.nz + ftz
# torques from the tangential force at the contact point: tau_i = ai n x F, tau_j = aj n x F
cx = g.ny * ftz - g.nz * fty
cy = g.nz * ftx - g.nx * ftz
cz = g.nx * fty - g.ny * ftx
tix = g.ai * cx
tiy = g.ai * cy
tiz = g.ai * cz
tjx = g.aj * cx
tjy = g.aj * cy
tjz = g.aj * cz
# moments: on j, minus on i (added inside each branch, which keeps the rounding of the products
# above whether a moment law is on or not)''', 1)
    for row in order:
        if row.combine == "moment":
            _pair_row(w, row, assigned)
    w("return fx, fy, fz, tix, tiy, tiz, tjx, tjy, tjz, g.delta, 1, sliding, fn, fntot, ftx, fty, ftz\n", 1)
    # ---------------------------------------------------------------- wall law
    walls = [r for r in order if r.wall]
    base = walls[0]  # the elastic law: its wall call gives (force, secant stiffness)
    w('\n@numba.njit(**KERNEL, inline="always")')
    w("def wall_contact(x, r, m, v, wpos_k, sign, lp, li):")
    w('''"""Normal force on a particle from one wall (along +sign*axis) and the contact stiffness.

x, v: particle coordinate and velocity along the wall axis; r radius; m mass; wpos_k: wall
coordinate; sign = +1 lower wall, -1 upper wall. The wall is a flat rigid body of the grain law:
every slot whose row has a wall call adds its normal force (the separating velocity is sign * v).
Returns (force on particle along the axis [N], secant stiffness [N/m], elastic force [N]).
"""
delta = r - sign * (x - wpos_k)
if delta <= 0.0:
    return 0.0, 0.0, 0.0
dim = lp[0]''', 1)
    _dispatch(w, base, 1, lambda e, o: f"fe, kw = {_call(base, e, base.wall, o)}")
    w("f = fe", 1)
    for row in walls[1:]:
        _dispatch(w, row, 1, lambda e, o, row=row: f"f += {_call(row, e, row.wall, o)}")
    w("return sign * f, kw, fe", 1)
    # ---------------------------------------------------------------- batch kernels for measure/simulation
    w('''

@numba.njit(**KERNEL)
def contact_stiffness(lp, li, ri, rj, delta):
    """Per contact (C,): normal tangent stiffness kn [N/m], tangential kt [N/m] and the rotational
    stiffness of the moment springs [N m/rad]; ri, rj, delta (C,) [m]."""
    dim = lp[0]
    n = ri.shape[0]
    kn = np.zeros(n)
    kt = np.zeros(n)
    kr = np.zeros(n)
    for c in range(n):''')
    stiff = [r for r in order if r.stiffness]
    _dispatch(w, base, 2, lambda e, o: f"a, b = {_call(base, e, base.stiffness, o)}")
    w("kn[c] = a", 2)
    into = {"normal": "kn", "shear": "kt", "moment": "kr"}
    for row in stiff:
        if row is not base:
            _dispatch(w, row, 2, lambda e, o, row=row: f"{into[row.combine]}[c] += {_call(row, e, row.stiffness, o)}")
    w("return kn, kt, kr", 1)
    w('''

@numba.njit(**KERNEL)
def contact_energy(lp, li, ri, rj, delta, fn, hist):
    """Elastic energy [J] (per metre in 2D) stored at each contact (C,) by every effect of the model.

    ri, rj, delta, fn (C,) [m, N]: radii, overlap, elastic normal force; hist (C, H) their history."""
    dim = lp[0]
    n = ri.shape[0]
    out = np.zeros(n)
    for c in range(n):''')
    energy = "energy(lp, {o}, dim, ri[c], rj[c], delta[c], fn[c], kt, hist, c, {h})"
    _dispatch(w, base, 2, lambda e, o: (f"a, kt = {_call(base, e, base.stiffness, o)}\n"
                                        f"u = {_call(base, e, energy, o)}"))
    for row in order:
        if row.energy and row is not base:
            _dispatch(w, row, 2, lambda e, o, row=row: f"u += {_call(row, e, energy, o)}")
    w("out[c] = u", 2)
    w("return out", 1)
    w('''

@numba.njit(**KERNEL)
def wall_forces(lp, li, delta, r):
    """Elastic force [N], stored energy [J] and tangent stiffness dF/ddelta [N/m] of particle-wall
    contacts (K,) of overlap delta and radius r. The stiffness is a central difference over 1e-4 of
    the overlap (exact for a linear law, to 1e-8 for Hertz), so that any normal law's wall_force
    gives it without declaring it (the time-step estimate needs it)."""
    dim = lp[0]
    n = r.shape[0]
    fe = np.zeros(n)
    u = np.zeros(n)
    kt = np.zeros(n)
    for c in range(n):
        h = 1e-4 * delta[c]''')

    def at(template, d):
        return template.replace("delta, r)", f"{d}, r[c])")

    _dispatch(w, base, 2, lambda e, o: (
        f"fe[c], kw = {_call(base, e, at(base.wall, 'delta[c]'), o)}\n"
        f"u[c] = {_call(base, e, base.wall_energy, o)}\n"
        f"fa, ka = {_call(base, e, at(base.wall, 'delta[c] + h'), o)}\n"
        f"fb, kb = {_call(base, e, at(base.wall, 'delta[c] - h'), o)}\n"
        "kt[c] = (fa - fb) / (2.0 * h)"))
    w("return fe, u, kt", 1)
    # ---------------------------------------------------------------- engine loops
    # an effect set in which nothing holds a pair keeps no pairs at a rebuild (a shorter compilation)
    holding = any(not e.is_none and w.has(row.name, e.name)
                  for row in SLOT_TABLE if row.holds for e in registry()[row.name].values())
    for name, opts in engine.LOOPS.items():
        extra = "".join(f", {k}={v!r}" for k, v in opts.items())
        w(f"\n\n@numba.njit(**KERNEL{extra})")
        if name == "_keep_held" and not holding:
            w(inspect.getsource(engine._keep_held_none).rstrip().replace("def _keep_held_none(", "def _keep_held(", 1))
        else:
            w(inspect.getsource(getattr(engine, name)).rstrip())
    w("")
    return "\n".join(w.lines)


def registry_hash(source: str | None = None, only: frozenset | None = None) -> str:
    """Hash of the registry and of the source of every module compiled into the kernels of the
    effects ``only`` (:func:`effect_set`; None: all), ``source`` their kernel source when the caller
    has it already. The source names the effects, so two effect sets never share a file."""
    h = hashlib.sha256()
    h.update((kernel_source(only) if source is None else source).encode())
    mods = [sys.modules.get(m) or importlib.import_module(m) for m in _DEPENDENCIES]
    mods += [e.module for slot, models in registry().items() for name, e in models.items()
             if not e.is_none and (only is None or (slot, name) in only)]
    for m in mods:
        h.update(inspect.getsource(m).encode())
    return h.hexdigest()[:16]


def _kernel_dir() -> Path:
    env = os.environ.get("LIQUEFY_KERNEL_DIR")
    return Path(env) if env else user_cache() / "kernels"


def _write(path: Path, source: str) -> None:
    """Write the kernel file atomically (a reader never sees half of it)."""
    tmp = path.with_name(f"{path.stem}.{os.getpid()}.tmp")
    try:
        tmp.write_text(source)
        tmp.replace(path)
    except OSError as e:
        tmp.unlink(missing_ok=True)
        raise RuntimeError(f"cannot write the generated kernel file {path} ({e.strerror}); set "
                           f"LIQUEFY_KERNEL_DIR to a writable folder") from None


def _checked(path: Path, source: str) -> None:
    """Make ``path`` hold exactly ``source`` before anything imports it.

    The file is named by a hash of the registry, but a name proves nothing about the content: a
    file edited, truncated or planted in ``$LIQUEFY_KERNEL_DIR`` or the user's cache would otherwise
    run at import. Its SHA-256 is compared with that of the source the generator gives for this
    registry; a mismatch is written anew with a message, never imported.
    """
    want = hashlib.sha256(source.encode()).hexdigest()
    try:
        have = hashlib.sha256(path.read_bytes()).hexdigest()
    except FileNotFoundError:
        have = None
    except OSError as e:
        have = f"unreadable ({e.strerror})"
    if have == want:
        return
    if have is not None:
        sys.stderr.write(f"liquefy: the generated kernel file {path} does not match the source it must hold "
                         f"(sha256 {have[:12]}, expected {want[:12]}: edited or damaged); writing it anew\n")
    # written only when missing or wrong, never rewritten otherwise: numba's cache checks its time stamp
    _write(path, source)
    if hashlib.sha256(path.read_bytes()).hexdigest() != want:
        raise RuntimeError(f"the generated kernel file {path} changed while it was written; it was not imported")


def kernels(names: dict | None = None) -> ModuleType:
    """Import (writing it first if needed) the kernel module of the current registry, after checking
    that the file holds exactly the source the generator gives (see :func:`_checked`).

    names: {slot: sub-model} of a model: the module compiles in that model's effects only (what a
    :class:`~liquefy.simulation.Simulation` runs); None: every registered effect (any model's lp, li)."""
    from . import registry_version

    # by the names as given first: a Simulation asks at every run call, and effect_set reads the registry
    version = (registry_version(), None if names is None else tuple(sorted(names.items())))
    if version in _by_version:
        return _by_version[version]
    only = effect_set(names)
    source = kernel_source(only)
    key = registry_hash(source, only)
    if key in _loaded:
        _by_version[version] = _loaded[key]
        return _loaded[key]
    d = _kernel_dir()
    d.mkdir(parents=True, exist_ok=True)
    path = d / f"kernels_{key}.py"
    _checked(path, source)
    modname = f"liquefy_kernels_{key}"
    spec = importlib.util.spec_from_file_location(modname, path)
    module = importlib.util.module_from_spec(spec)
    # numba rebuilds a cached function's environment by importing its module by name
    sys.modules[modname] = module
    # the checked text itself is run, not the file read again (nor a .pyc beside it): what runs is
    # what was checked; the file name stays the code's, which numba's cache keys by
    exec(compile(source, str(path), "exec"), module.__dict__)
    _loaded[key] = _by_version[version] = module
    return module


def main(argv=None) -> int:
    """``python -m liquefy.effects.generate``: print the generated kernel source and its path."""
    print(kernel_source())
    print(f"# file: {_kernel_dir() / ('kernels_' + registry_hash() + '.py')}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
