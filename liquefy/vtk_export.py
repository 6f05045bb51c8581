"""Snapshots of a run as VTK files for ParaView and VisIt: ``liquefy export OUTDIR --vtk``.

For every snapshot ``OUTDIR/snapshots/snap_<step>.npz`` (written by the driver, the format
``fabric.load_snapshot`` reads) three unstructured-grid files (``.vtu``, written by meshio) go to
``OUTDIR/vtk`` (or ``dest``):

  * ``particles_<step>.vtu``: one vertex per particle at its centre (z = 0 in 2D), point data
    ``radius`` [m], ``velocity`` (N, 3) [m/s], ``displacement`` (N, 3) [m] since the first
    snapshot of the run, ``coordination`` (particle-particle contacts of the particle) and ``id``;
  * ``contacts_<step>.vtu``: the contact network, one line per particle-particle contact between
    the two centres, cell data ``normal_force`` [N] (compression > 0), ``force`` (C, 3) [N] (by
    the first particle on the second) and ``sliding`` (0/1);
  * ``walls_<step>.vtu``: the box of walls as one cell (a quad in 2D, a hexahedron in 3D).

and three ``.pvd`` collections (``particles.pvd``, ``contacts.pvd``, ``walls.pvd``) that list the
files with the simulated time [s] of each, so that a whole test plays as a time series. meshio has
no ``.pvd`` writer; the collection is a three-element XML index written with ``xml.etree``.

In ParaView: File > Open ``particles.pvd`` (Apply), then Filters > Glyph with glyph type Sphere,
scale array ``radius``, scale factor 2 (the glyph's default size is a diameter), and colour by
``coordination`` or ``velocity``; open ``contacts.pvd`` to see the force network (colour by
``normal_force``, or a Tube filter scaled by it) and ``walls.pvd`` with the Outline or Wireframe
representation. VisIt opens the ``.pvd`` files (or the ``.vtu`` series) the same way.
"""
from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np


def _as3(a: np.ndarray) -> np.ndarray:
    """(N, 2) or (N, 3) -> (N, 3) with z = 0 for 2D."""
    a = np.asarray(a, dtype=np.float64)
    if a.ndim == 2 and a.shape[1] == 2:
        return np.column_stack([a, np.zeros(a.shape[0])])
    return a.reshape(-1, 3) if a.size else np.zeros((0, 3))


def coordination(n: int, ids: np.ndarray) -> np.ndarray:
    """(n,) number of particle-particle contacts of each particle from the (C, 2) contact ids."""
    ids = np.asarray(ids, dtype=np.int64).reshape(-1, 2)
    return np.bincount(ids.ravel(), minlength=n).astype(np.int64)


def box_cell(lo, hi):
    """Corners and cell of the wall box: 2D a quad (4, 3), 3D a hexahedron (8, 3) in VTK order."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    if lo.size == 2:
        pts = np.array([[lo[0], lo[1], 0.0], [hi[0], lo[1], 0.0], [hi[0], hi[1], 0.0], [lo[0], hi[1], 0.0]])
        return pts, ("quad", np.arange(4).reshape(1, 4))
    x0, y0, z0 = lo
    x1, y1, z1 = hi
    pts = np.array([[x0, y0, z0], [x1, y0, z0], [x1, y1, z0], [x0, y1, z0],
                    [x0, y0, z1], [x1, y0, z1], [x1, y1, z1], [x0, y1, z1]])
    return pts, ("hexahedron", np.arange(8).reshape(1, 8))


def write_pvd(path, entries) -> Path:
    """A ParaView collection: entries are (time [s], file name relative to ``path``'s folder)."""
    root = ET.Element("VTKFile", type="Collection", version="0.1", byte_order="LittleEndian")
    coll = ET.SubElement(root, "Collection")
    for t, name in entries:
        ET.SubElement(coll, "DataSet", timestep=repr(float(t)), group="", part="0", file=str(name))
    ET.indent(root)
    path = Path(path)
    ET.ElementTree(root).write(path, xml_declaration=True, encoding="utf-8")
    return path


def snapshot_files(outdir) -> list[Path]:
    """The snapshots of a run folder in step order."""
    snaps = Path(outdir) / "snapshots"
    if not snaps.is_dir():
        raise FileNotFoundError(f"{snaps} does not exist: {outdir} is not the output folder of a run")
    files = sorted(snaps.glob("snap_*.npz"), key=lambda p: int(p.stem[5:]) if p.stem[5:].isdigit() else -1)
    if not files:
        raise ValueError(f"{snaps} holds no snapshots (snap_<step>.npz)")
    return files


#: the arrays of a snapshot the export needs (``velocities`` and ``run_id`` are optional)
_NEEDED = ("step", "time", "positions", "radii", "contact_ids", "contact_fn", "contact_force", "contact_sliding",
           "box_lo", "box_hi")


def read_snapshot(f: Path) -> dict:
    """The arrays of one snapshot the export needs (plus ``velocities``, ``run_id`` if there);
    ValueError naming the file for one that is truncated, damaged or not a snapshot."""
    import zipfile
    import zlib

    if f.is_dir():
        raise ValueError(f"{f} is a folder, not a snapshot file")
    try:
        with np.load(f, allow_pickle=False) as z:
            missing = [k for k in _NEEDED if k not in z.files]
            if missing:
                raise ValueError(f"lacks {missing}")
            return {k: z[k] for k in (*_NEEDED, "velocities", "run_id") if k in z.files}
    except (zipfile.BadZipFile, EOFError, ValueError, KeyError, OSError, zlib.error, AttributeError, RuntimeError,
            NotImplementedError) as exc:   # the last two: damaged zip headers (encrypted, unknown compression)
        if isinstance(exc, FileNotFoundError):
            raise
        raise ValueError(f"{f} is not a readable snapshot (truncated, damaged or not written by liquefy: "
                         f"{type(exc).__name__}{': ' + str(exc)[:80] if str(exc) else ''})") from None


def check_snapshots(outdir, files) -> None:
    """Read every snapshot once (a damaged one is a ValueError naming it) and refuse a mix of runs:
    every snapshot must carry the run id of ``outdir/meta.json`` (when it names one), else the run
    id of the first snapshot, and the particle count of the first."""
    import json

    try:
        in_meta = json.loads((Path(outdir) / "meta.json").read_text()).get("run_id")
    except (OSError, ValueError, AttributeError):
        in_meta = None
    expected, source, first = (in_meta, f"{Path(outdir) / 'meta.json'}", None) if isinstance(in_meta, str) \
        else (None, None, None)
    for f in files:
        z = read_snapshot(f)
        rid = str(z["run_id"]) if "run_id" in z else None
        n = int(np.asarray(z["radii"]).size)
        if first is None:
            first = (f, n)
            if source is None:
                expected, source = rid, f.name
        if rid != expected:
            raise ValueError(f"{f} is of run {rid or 'unknown'}, not of run {expected or 'unknown'} ({source}): "
                             "snapshots of two runs are not exported together")
        if n != first[1]:
            raise ValueError(f"{f} has {n} particles, {first[0].name} {first[1]}: not one run")


def export_vtk(outdir, dest=None) -> dict:
    """Write every snapshot of the run in ``outdir`` as VTK (module docstring) into ``dest``
    (default ``outdir/vtk``). Returns {dest, snapshots: count, pvd: {particles, contacts, walls}:
    paths, velocity: whether the snapshots held velocities (older runs' did not: zeros written)}.

    Whole or nothing: every snapshot is read and checked first (:func:`check_snapshots`: a
    truncated one, or snapshots of two runs, is a ValueError naming the file, and nothing is
    written); the files are written into a temporary folder beside ``dest`` and moved into it at
    the end, the ``.pvd`` collections last."""
    import os
    import shutil
    import tempfile

    files = snapshot_files(outdir)
    check_snapshots(outdir, files)
    dest = Path(dest) if dest is not None else Path(outdir) / "vtk"
    dest.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(dir=dest.parent, prefix=f".{dest.name}.tmp-"))
    try:
        has_vel, pvd_names = _write_series(files, tmp)
        if not dest.exists():
            os.rename(tmp, dest)
        else:
            for name in sorted(os.listdir(tmp), key=lambda n: n.endswith(".pvd")):   # the collections last
                os.replace(tmp / name, dest / name)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return {"dest": dest, "snapshots": len(files), "pvd": {k: dest / v for k, v in pvd_names.items()},
            "velocity": has_vel}


def _write_series(files, dest: Path) -> tuple[bool, dict]:
    """Write the .vtu files of ``files`` and the three .pvd collections into ``dest``."""
    import meshio

    series = {"particles": [], "contacts": [], "walls": []}
    ref = None
    has_vel = True
    for f in files:
        z = read_snapshot(f)
        step, t = int(z["step"]), float(z["time"])
        x = _as3(z["positions"])
        r = np.asarray(z["radii"], float)
        n = r.size
        if "velocities" in z:
            v = _as3(z["velocities"])
        else:
            has_vel = False
            v = np.zeros((n, 3))
        ids = np.asarray(z["contact_ids"], np.int64).reshape(-1, 2)
        fn = np.asarray(z["contact_fn"], float)
        force = _as3(z["contact_force"])
        sliding = np.asarray(z["contact_sliding"]).astype(np.int8)
        lo, hi = z["box_lo"], z["box_hi"]
        if ref is None:
            ref = x.copy()
        name = f"particles_{step:09d}.vtu"
        meshio.write(dest / name, meshio.Mesh(
            x, [("vertex", np.arange(n).reshape(-1, 1))],
            point_data={"radius": r, "velocity": v, "displacement": x - ref,
                        "coordination": coordination(n, ids), "id": np.arange(n, dtype=np.int64)}))
        series["particles"].append((t, name))
        name = f"contacts_{step:09d}.vtu"
        meshio.write(dest / name, meshio.Mesh(
            x, [("line", ids)], cell_data={"normal_force": [fn], "force": [force], "sliding": [sliding]}))
        series["contacts"].append((t, name))
        pts, cell = box_cell(lo, hi)
        name = f"walls_{step:09d}.vtu"
        meshio.write(dest / name, meshio.Mesh(pts, [cell]))
        series["walls"].append((t, name))
    for k, v in series.items():
        write_pvd(dest / f"{k}.pvd", v)
    return has_vel, {k: f"{k}.pvd" for k in series}
