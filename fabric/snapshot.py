"""A saved state of a disc (2D) or sphere (3D) packing, as plain arrays.

The solver writes snapshots as ``.npz`` files with the keys below; :func:`load_snapshot` reads
exactly these, and :meth:`Snapshot.from_arrays` builds the same object from arrays a user has
(YADE or PFC output, a synthetic lattice), deriving what it can from the geometry.

Keys (N particles, C contacts, dim = 2 or 3, SI units):

==========================  ==========  ===============================================
key                         shape       meaning
==========================  ==========  ===============================================
``dim``                     ()          2 or 3
``time``                    ()          simulation time [s]
``step``                    ()          time step index (optional, default -1)
``positions``               (N, dim)    particle centres [m]
``radii``                   (N,)        particle radii [m]
``box_lo``, ``box_hi``      (dim,)      inner faces of the rigid walls [m]
``contact_ids``             (C, 2)      particle indices i < j of touching pairs
``contact_normal``          (C, dim)    unit vector from i to j
``contact_branch``          (C, dim)    vector from centre i to centre j [m]
``contact_force``           (C, dim)    force exerted BY i ON j [N]
``contact_fn``              (C,)        normal force, compression positive [N]
``contact_ft``              (C, dim)    tangential force vector [N]
``contact_sliding``         (C,)        True where |ft| is at the Coulomb limit
``contact_rolling_moment``  (C, 3)      rolling moment [N m] (zeros without rolling)
``rolling_active``          ()          bool: rolling resistance switched on
``friction``                ()          contact friction coefficient tan(phi)
``wall_contacts``           (W,)        particle-wall contacts per wall (optional)
``run_id``                  ()          str: the run that wrote it, as in its meta.json (optional;
                                        :func:`fabric.track.check_run` compares them)
==========================  ==========  ===============================================

In 2D, forces are per unit thickness exactly as the solver reports them; nothing in ``fabric``
depends on the thickness.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field, replace

import numpy as np

from .checks import as_array, check_dim

KEYS = (
    "dim", "time", "step", "positions", "radii", "box_lo", "box_hi", "contact_ids",
    "contact_normal", "contact_branch", "contact_force", "contact_fn", "contact_ft",
    "contact_sliding", "contact_rolling_moment", "rolling_active", "friction", "wall_contacts",
)


@dataclass(frozen=True)
class Snapshot:
    """One saved state. Build it with :meth:`from_arrays` or :func:`load_snapshot`.

    Attributes carry the shapes and units listed in the module docstring.
    """

    dim: int
    positions: np.ndarray
    radii: np.ndarray
    box_lo: np.ndarray
    box_hi: np.ndarray
    contact_ids: np.ndarray
    contact_normal: np.ndarray
    contact_branch: np.ndarray
    contact_force: np.ndarray
    contact_fn: np.ndarray
    contact_ft: np.ndarray
    contact_sliding: np.ndarray
    contact_rolling_moment: np.ndarray
    rolling_active: bool = False
    friction: float = float("nan")
    time: float = 0.0
    step: int = -1
    wall_contacts: np.ndarray | None = None
    source: str = field(default="", compare=False)

    @property
    def n_particles(self) -> int:
        """Number of particles N."""
        return int(self.radii.shape[0])

    @property
    def n_contacts(self) -> int:
        """Number of particle-particle contacts C."""
        return int(self.contact_ids.shape[0])

    @property
    def box_size(self) -> np.ndarray:
        """Box edge lengths (dim,) [m]."""
        return self.box_hi - self.box_lo

    @property
    def box_measure(self) -> float:
        """Box area (2D, m^2) or volume (3D, m^3)."""
        return float(np.prod(self.box_size))

    @property
    def particle_measures(self) -> np.ndarray:
        """Particle areas pi r^2 (2D) or volumes 4/3 pi r^3 (3D), shape (N,)."""
        if self.dim == 2:
            return np.pi * self.radii**2
        return 4.0 / 3.0 * np.pi * self.radii**3

    def transformed(self, rotation=None, translation=None, scale=1.0, box_lo=None, box_hi=None):
        """Return a copy moved rigidly and scaled: x -> scale * R x + t.

        Forces are scaled by ``scale**(dim-1)`` (the same stress), moments by ``scale**dim``.
        Since the box must stay axis-aligned, pass the new ``box_lo``/``box_hi`` when the
        rotation is not a signed permutation of the axes; otherwise the box corners are mapped.

        rotation: (dim, dim) orthogonal matrix or None; translation: (dim,) [m] or None.
        """
        d = self.dim
        R = np.eye(d) if rotation is None else as_array(rotation, "rotation", (d, d))
        if not np.allclose(R @ R.T, np.eye(d), atol=1e-10):
            raise ValueError("rotation must be an orthogonal (dim, dim) matrix")
        t = np.zeros(d) if translation is None else as_array(translation, "translation", (d,))
        s = float(scale)
        if not s > 0:
            raise ValueError(f"scale must be > 0, got {scale!r}")
        fs = s ** (d - 1)
        if box_lo is None or box_hi is None:
            c1 = s * (R @ self.box_lo) + t
            c2 = s * (R @ self.box_hi) + t
            lo, hi = np.minimum(c1, c2), np.maximum(c1, c2)
        else:
            lo = as_array(box_lo, "box_lo", (d,))
            hi = as_array(box_hi, "box_hi", (d,))
        R3 = np.eye(3)
        R3[:d, :d] = R
        if d == 2:
            # a 2D rolling moment is about z; a reflection flips its sign
            R3[2, 2] = np.linalg.det(R)
        else:
            R3 = R3 * np.linalg.det(R)  # moments are axial vectors
        return replace(
            self,
            positions=s * self.positions @ R.T + t,
            radii=s * self.radii,
            box_lo=lo,
            box_hi=hi,
            contact_normal=self.contact_normal @ R.T,
            contact_branch=s * self.contact_branch @ R.T,
            contact_force=fs * self.contact_force @ R.T,
            contact_fn=fs * self.contact_fn,
            contact_ft=fs * self.contact_ft @ R.T,
            contact_rolling_moment=fs * s * self.contact_rolling_moment @ R3.T,
        )

    @classmethod
    def from_arrays(cls, positions, radii, box_lo, box_hi, contact_ids=None, contact_force=None,
                    contact_normal=None, contact_branch=None, contact_fn=None, contact_ft=None,
                    contact_sliding=None, contact_rolling_moment=None, rolling_active=False,
                    friction=float("nan"), time=0.0, step=-1, wall_contacts=None, dim=None,
                    source=""):
        """Build a snapshot from arrays, filling what is missing from the geometry.

        Required: ``positions`` (N, dim) [m], ``radii`` (N,) [m], ``box_lo``/``box_hi`` (dim,)
        [m]. Contacts: ``contact_ids`` (C, 2) (any order within a pair; pairs are sorted to i < j
        and the force sign is flipped for swapped pairs). Missing normals and branches come from
        the positions; a missing ``contact_force`` is rebuilt from ``contact_fn`` and
        ``contact_ft``; missing ``contact_fn``/``contact_ft`` come from splitting the force along
        the normal. Missing sliding flags default to False, rolling moments to zero.
        """
        pos = np.asarray(positions, dtype=float)
        if pos.ndim != 2:
            raise ValueError(f"positions must have shape (N, dim), got {pos.shape}")
        d = check_dim(pos.shape[1] if dim is None else dim)
        pos = as_array(pos, "positions", (None, d))
        n = pos.shape[0]
        r = as_array(radii, "radii", (n,))
        if n and not np.all(r > 0):
            raise ValueError("radii must all be > 0")
        lo = as_array(box_lo, "box_lo", (d,))
        hi = as_array(box_hi, "box_hi", (d,))
        if not np.all(hi > lo):
            raise ValueError(f"box_hi must exceed box_lo on every axis, "
                             f"got box_lo={lo}, box_hi={hi}")

        ids = np.zeros((0, 2), dtype=np.int64) if contact_ids is None else contact_ids
        ids = as_array(ids, "contact_ids", (None, 2), dtype=np.int64)
        c = ids.shape[0]
        if c and (ids.min() < 0 or ids.max() >= n):
            raise ValueError(f"contact_ids must lie in [0, {n - 1}] (N = {n} particles)")
        if c and np.any(ids[:, 0] == ids[:, 1]):
            raise ValueError("contact_ids must not pair a particle with itself")
        swap = ids[:, 0] > ids[:, 1]
        sign = np.where(swap, -1.0, 1.0)[:, None]
        ids = np.where(swap[:, None], ids[:, ::-1], ids)

        def vec(val, name):
            if val is None:
                return None
            return as_array(val, name, (c, d))

        branch = vec(contact_branch, "contact_branch")
        branch = pos[ids[:, 1]] - pos[ids[:, 0]] if branch is None else sign * branch
        normal = vec(contact_normal, "contact_normal")
        if normal is None:
            length = np.linalg.norm(branch, axis=1)
            if c and not np.all(length > 0):
                raise ValueError("contact_branch has zero length for some contacts: "
                                 "coincident centres")
            normal = branch / length[:, None] if c else np.zeros((0, d))
        else:
            normal = sign * normal
            if c and not np.allclose(np.linalg.norm(normal, axis=1), 1.0, atol=1e-6):
                raise ValueError("contact_normal must hold unit vectors")

        force = vec(contact_force, "contact_force")
        fn = None if contact_fn is None else as_array(contact_fn, "contact_fn", (c,))
        ft = vec(contact_ft, "contact_ft")
        if force is None:
            if fn is None and c == 0:
                fn = np.zeros(0)
            elif fn is None:
                raise ValueError("give contact_force or contact_fn (with optional contact_ft)")
            ft = np.zeros((c, d)) if ft is None else sign * ft
            force = fn[:, None] * normal + ft
        else:
            force = sign * force
            if fn is None:
                fn = np.einsum("ij,ij->i", force, normal)
            if ft is None:
                ft = force - fn[:, None] * normal
            else:
                ft = sign * ft
        sliding = (np.zeros(c, dtype=bool) if contact_sliding is None
                   else as_array(contact_sliding, "contact_sliding", (c,), dtype=bool))
        rm = (np.zeros((c, 3)) if contact_rolling_moment is None
              else as_array(contact_rolling_moment, "contact_rolling_moment", (c, 3)))
        wc = None if wall_contacts is None else np.asarray(wall_contacts, dtype=np.int64).ravel()
        return cls(dim=d, positions=pos, radii=r, box_lo=lo, box_hi=hi, contact_ids=ids,
                   contact_normal=normal, contact_branch=branch, contact_force=force,
                   contact_fn=fn, contact_ft=ft, contact_sliding=sliding,
                   contact_rolling_moment=rm, rolling_active=bool(rolling_active),
                   friction=float(friction), time=float(time), step=int(step),
                   wall_contacts=wc, source=str(source))

    def to_npz_dict(self) -> dict:
        """The arrays under the solver's ``.npz`` key names."""
        out = {k: getattr(self, k) for k in KEYS if k != "wall_contacts"}
        if self.wall_contacts is not None:
            out["wall_contacts"] = self.wall_contacts
        return out


def as_snapshot(obj) -> Snapshot:
    """Accept a :class:`Snapshot`, a path to an ``.npz`` file, or a mapping of the npz keys."""
    if isinstance(obj, Snapshot):
        return obj
    if isinstance(obj, (str, os.PathLike)):
        return load_snapshot(obj)
    if hasattr(obj, "keys"):
        return _from_mapping(obj, source="")
    raise TypeError("expected a Snapshot, an .npz path or a mapping of arrays, "
                    f"got {type(obj).__name__}")


def _from_mapping(data, source):
    keys = set(data.keys())
    missing = {"positions", "radii", "box_lo", "box_hi"} - keys
    if missing:
        raise ValueError(f"snapshot {source or '<mapping>'} lacks required keys {sorted(missing)}")

    def get(key, default=None):
        return data[key] if key in keys else default

    def scalar(key, default):
        v = get(key, None)
        return default if v is None else np.asarray(v).item()

    return Snapshot.from_arrays(
        positions=get("positions"), radii=get("radii"), box_lo=get("box_lo"),
        box_hi=get("box_hi"), contact_ids=get("contact_ids"), contact_force=get("contact_force"),
        contact_normal=get("contact_normal"), contact_branch=get("contact_branch"),
        contact_fn=get("contact_fn"), contact_ft=get("contact_ft"),
        contact_sliding=get("contact_sliding"),
        contact_rolling_moment=get("contact_rolling_moment"),
        rolling_active=bool(scalar("rolling_active", False)),
        friction=float(scalar("friction", float("nan"))), time=float(scalar("time", 0.0)),
        step=int(scalar("step", -1)), wall_contacts=get("wall_contacts"),
        dim=None if "dim" not in keys else int(scalar("dim", 0)), source=source,
    )


def load_snapshot(path) -> Snapshot:
    """Read one solver snapshot (``.npz`` with the keys of the module docstring)."""
    path = os.fspath(path)
    if os.path.isdir(path):
        raise ValueError(f"{path} is a folder, not a snapshot file")
    if not os.path.isfile(path):
        raise FileNotFoundError(f"snapshot file not found: {path}")
    try:
        return _from_mapping(read_npz(path), source=path)
    except (ValueError, TypeError, OverflowError) as exc:   # an array of the wrong shape or type: the file is named
        msg = str(exc)
        raise ValueError(msg if path in msg else f"snapshot {path}: {msg}") from None


def read_npz(path) -> dict:
    """Every array of the ``.npz`` at ``path`` (no pickles); ValueError naming the file for one that
    is truncated, damaged or not an ``.npz`` (the error of the zip or numpy reader does not)."""
    import zipfile
    import zlib

    try:
        with np.load(os.fspath(path), allow_pickle=False) as data:
            return {k: data[k] for k in data.files}
    except (zipfile.BadZipFile, EOFError, ValueError, KeyError, zlib.error, AttributeError, OSError, RuntimeError,
            NotImplementedError) as exc:   # the last two: damaged zip headers (encrypted, unknown compression)
        if isinstance(exc, FileNotFoundError):
            raise
        raise ValueError(f"{os.fspath(path)} is not a readable snapshot (truncated, damaged or not written by "
                         f"liquefy: {type(exc).__name__})") from None


def save_snapshot(snapshot: Snapshot, path) -> None:
    """Write a snapshot under the solver's key names (``np.savez_compressed``)."""
    np.savez_compressed(os.fspath(path), **snapshot.to_npz_dict())


def particle_wall_contacts(snapshot: Snapshot) -> np.ndarray:
    """Walls each particle touches, from geometry: count of faces closer than its radius.

    Returns (N,) int. The rigid walls are the faces of the box; a particle touches a wall when
    the distance from its centre to that face is smaller than its radius (overlap > 0), the same
    rule that makes a particle-particle contact.
    """
    p, r = snapshot.positions, snapshot.radii[:, None]
    lo = (p - snapshot.box_lo) < r
    hi = (snapshot.box_hi - p) < r
    return lo.sum(axis=1) + hi.sum(axis=1)
