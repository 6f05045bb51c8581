"""Output folders: one run per folder, never two runs mixed in one.

A run's results in its folder are ``meta.json``, ``history.csv``, ``snapshots/snap_*.npz`` and
``checkpoints/ckpt_*`` (:data:`RESULTS`); a sample cache or a ``config.json`` alone are not results
(a run that stopped while its sample was being prepared left nothing to mix). A new run into a
folder that holds results refuses, naming the folder and what it holds (:func:`claim`), unless it
is told to clear the folder first (``liquefy run --overwrite``, ``overwrite=True`` in Python) or to
continue the run there (``--resume``).

Every run has a run id (:func:`new_run_id`), written into ``meta.json`` and into every snapshot
(key ``run_id``), so that a reader (``liquefy fabric``) can check that the snapshots it finds are
those of the run that ``meta.json`` describes.
"""
from __future__ import annotations

import json
import os
import secrets
import shutil
import time
from pathlib import Path

#: what a run writes that another run must not be mixed with
RESULTS = ("meta.json", "history.csv", "snapshots", "checkpoints")


def new_run_id() -> str:
    """A unique id: UTC date and time plus 8 random hex digits, e.g. ``20261213T101502-3fa9c2d1``."""
    return f"{time.strftime('%Y%m%dT%H%M%S', time.gmtime())}-{secrets.token_hex(4)}"


def run_id_of(outdir) -> str | None:
    """The run id in ``outdir/meta.json`` (None: no meta.json, unreadable, or written before run ids)."""
    try:
        meta = json.loads((Path(outdir) / "meta.json").read_text())
    except (OSError, ValueError):
        return None
    rid = meta.get("run_id") if isinstance(meta, dict) else None
    return rid if isinstance(rid, str) else None


def results_in(outdir) -> list[str]:
    """What of a run's results ``outdir`` holds: e.g. ``['meta.json', 'history.csv', '9 snapshots']``."""
    d = Path(outdir)
    if not d.is_dir():
        return []
    found = [name for name in ("meta.json", "history.csv") if (d / name).exists()]
    snaps = len(list((d / "snapshots").glob("snap_*.npz")))
    if snaps:
        found.append(f"{snaps} snapshot{'s' if snaps != 1 else ''}")
    if list((d / "checkpoints").glob("ckpt_*")):
        found.append("checkpoints")
    return found


def claim(outdir, *, overwrite: bool = False,
          how: str = "pass overwrite=True to clear it, or give another output folder") -> None:
    """Make ``outdir`` ready for a new run: nothing to do if it holds no results; with
    ``overwrite`` it is cleared; otherwise ValueError naming the folder, what it holds (and the
    run id of its meta.json) and ``how`` to go on."""
    found = results_in(outdir)
    if not found:
        return
    if overwrite:
        clear(outdir)
        return
    rid = run_id_of(outdir)
    raise ValueError(f"the output folder {outdir} holds the results of another run ({', '.join(found)}"
                     f"{f'; run id {rid}' if rid else ''}): {how}")


#: names liquefy itself gives to what it writes into a run folder (besides meta.json's ``files``)
#: (the figures of the protocols too: a Python caller's ``plot=True`` draws them after meta.json is final)
OWN_NAMES = (*RESULTS, "config.json", "config.json.tmp", "final_state.npz", "sample.npz", "sample_*.npz",
             "limits.json", "vtk", "fabric", "cyclic.png", "triaxial.png", "undrained.png", "compression.png",
             "limits.png")


def written_by_liquefy(outdir) -> set[str]:
    """The entries of ``outdir`` liquefy wrote: those its meta.json lists under ``files``
    (:func:`record_written`) and those with one of liquefy's own names (:data:`OWN_NAMES`)."""
    import fnmatch

    d = Path(outdir)
    try:
        listed = json.loads((d / "meta.json").read_text()).get("files", [])
    except (OSError, ValueError, AttributeError):
        listed = []
    listed = {str(x) for x in listed} if isinstance(listed, list) else set()
    return {p.name for p in d.iterdir() if p.name in listed or any(fnmatch.fnmatch(p.name, pat) for pat in OWN_NAMES)}


def record_written(outdir, before: set[str]) -> None:
    """Add to ``outdir/meta.json``'s ``files`` every entry of the folder not in ``before`` (what the
    command found there when it started): the list ``--overwrite`` may remove later."""
    d = Path(outdir)
    meta_path = d / "meta.json"
    try:
        meta = json.loads(meta_path.read_text())
    except (OSError, ValueError):
        return
    if not isinstance(meta, dict):
        return
    old = meta.get("files") if isinstance(meta.get("files"), list) else []
    meta["files"] = sorted(set(old) | {p.name for p in d.iterdir()} - (set(before) - set(old)))
    tmp = meta_path.with_name("meta.json.tmp")
    tmp.write_text(json.dumps(meta, indent=2))
    os.replace(tmp, meta_path)


def clear(outdir) -> None:
    """Remove everything inside ``outdir`` (the folder stays), if liquefy wrote all of it
    (:func:`written_by_liquefy`); else ValueError naming what it did not write, and nothing is
    removed. Refuses the working folder, one that contains it, the home folder and the root."""
    d = Path(outdir).resolve()
    cwd = Path.cwd().resolve()
    if d == Path(d.anchor) or d == Path.home().resolve() or d == cwd or d in cwd.parents:
        raise ValueError(f"will not clear {outdir}: it is the working folder, one that contains it, the home "
                         "folder or the root; give the run its own output folder")
    own = written_by_liquefy(d)
    foreign = sorted(p.name + ("/" if p.is_dir() else "") for p in d.iterdir() if p.name not in own)
    if foreign:
        shown = ", ".join(foreign[:5]) + (f" and {len(foreign) - 5} more" if len(foreign) > 5 else "")
        raise ValueError(f"will not clear {outdir}: it holds {shown}, which liquefy did not write (not listed in "
                         "its meta.json); move them away or give another output folder")
    for entry in d.iterdir():
        if entry.is_dir() and not entry.is_symlink():
            shutil.rmtree(entry)
        else:
            os.unlink(entry)
