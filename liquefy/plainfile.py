"""Plain-data files that cannot run code when read: what caches and checkpoints are made of.

A value made of ``None``, bools, ints, floats (NaN and infinities included), strings, lists,
tuples, dicts (any keys of these kinds), numpy arrays of numbers, bools or fixed-width strings,
numpy scalars, :class:`pathlib.Path` and dataclass instances of these is written by :func:`save`
into one ``.npz``: the structure as JSON (arrays by reference) in the entry ``tree``, each array
as its own entry. :func:`load` reads it with ``np.load(..., allow_pickle=False)`` and ``json``:
nothing in the file can name code to run. A dataclass comes back as an instance of its class only
when that class is already imported (its module in ``sys.modules``, the class a dataclass there):
the reader never imports a module a file names, and rebuilds the instance field by field
without calling ``__init__``. Anything else in a file is refused.

:func:`save` writes through a temporary file in the same folder and ``os.replace`` (atomic on
POSIX), so a reader sees a whole file or none; :func:`load` raises :class:`CorruptFile` (a
ValueError naming the file and what is wrong) for a truncated, foreign or malformed file.
"""
from __future__ import annotations

import dataclasses
import io
import json
import math
import os
import sys
import tempfile
import zipfile
import zlib
from pathlib import Path, PurePath

import numpy as np

FORMAT = "liquefy-plain-1"


class CorruptFile(ValueError):
    """A plain-data file that is truncated, malformed or not one of ours (names the file)."""


def _encode(obj, arrays: dict):
    if obj is None or isinstance(obj, (bool, str)):
        return obj
    if isinstance(obj, int):
        return obj
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else {"$float": repr(obj)}
    if isinstance(obj, np.ndarray):
        if obj.dtype.hasobject:
            raise TypeError("cannot store a numpy array of Python objects")
        name = f"a{len(arrays)}"
        arrays[name] = obj
        return {"$array": name}
    if isinstance(obj, np.generic):
        return {"$scalar": obj.dtype.str, "v": _encode(obj.item(), arrays)}
    if isinstance(obj, list):
        return [_encode(v, arrays) for v in obj]
    if isinstance(obj, tuple):
        return {"$tuple": [_encode(v, arrays) for v in obj]}
    if isinstance(obj, dict):
        return {"$dict": [[_encode(k, arrays), _encode(v, arrays)] for k, v in obj.items()]}
    if isinstance(obj, PurePath):
        return {"$path": str(obj)}
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        cls = type(obj)
        return {"$dataclass": f"{cls.__module__}:{cls.__qualname__}",
                "fields": {f.name: _encode(getattr(obj, f.name), arrays) for f in dataclasses.fields(obj)}}
    raise TypeError(f"cannot store a {type(obj).__name__} in a plain-data file (plain data, numpy arrays and "
                    "dataclasses of them only)")


def _imported_dataclass(name: str):
    module, _, qual = name.partition(":")
    obj = sys.modules.get(module)
    for part in qual.split(".") if obj is not None else ():
        obj = getattr(obj, part, None)
    if not (isinstance(obj, type) and dataclasses.is_dataclass(obj)):
        raise ValueError(f"names the class {name!r}, which is not an imported dataclass")
    return obj


def _decode(node, arrays):
    if node is None or isinstance(node, (bool, int, float, str)):
        return node
    if isinstance(node, list):
        return [_decode(v, arrays) for v in node]
    if not isinstance(node, dict) or len(node) not in (1, 2):
        raise ValueError(f"holds an entry of an unknown form ({type(node).__name__})")
    tag = next(iter(node))
    if tag == "$float" and node[tag] in ("nan", "inf", "-inf"):
        return float(node[tag])
    if tag == "$array":
        if node[tag] not in arrays:
            raise ValueError(f"lacks the array {node[tag]!r}")
        return arrays[node[tag]]
    if tag == "$scalar":
        return np.dtype(node[tag]).type(_decode(node["v"], arrays))
    if tag == "$tuple":
        return tuple(_decode(v, arrays) for v in node[tag])
    if tag == "$dict":
        return {_hashable(_decode(k, arrays)): _decode(v, arrays) for k, v in node[tag]}
    if tag == "$path":
        return Path(node[tag])
    if tag == "$dataclass":
        cls = _imported_dataclass(node[tag])
        obj = object.__new__(cls)
        for k, v in node["fields"].items():
            if k not in {f.name for f in dataclasses.fields(cls)}:
                raise ValueError(f"gives {cls.__name__} a field {k!r} it does not have")
            object.__setattr__(obj, k, _decode(v, arrays))
        return obj
    raise ValueError(f"holds an entry tagged {str(tag)[:40]!r}, not one liquefy writes")


def _hashable(k):
    if isinstance(k, (list, dict, np.ndarray)):
        raise ValueError("holds a dict key that is not a plain value")
    return k


def dumps(obj) -> bytes:
    """The bytes of the plain-data file of ``obj`` (TypeError for anything not plain data)."""
    arrays: dict = {}
    tree = json.dumps({"format": FORMAT, "value": _encode(obj, arrays)}, allow_nan=False)
    buf = io.BytesIO()
    np.savez(buf, tree=np.array(tree), **arrays)
    return buf.getvalue()


def save(obj, path) -> Path:
    """Write ``obj`` to ``path`` atomically (temporary file in the same folder, fsync, rename)."""
    path = Path(path)
    data = dumps(obj)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=".tmp-")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return path


def load(path):
    """The value :func:`save` wrote to ``path``; :class:`CorruptFile` naming the file for one that is
    truncated, malformed or not a liquefy plain-data file (OSError as the OS raises it)."""
    path = Path(path)
    try:
        z = np.load(path, allow_pickle=False)
        if not isinstance(z, np.lib.npyio.NpzFile):
            raise ValueError("is not a liquefy plain-data file (a bare numpy array)")
        with z:
            if "tree" not in z.files:
                raise ValueError("is not a liquefy plain-data file (no 'tree' entry)")
            arrays = {k: z[k] for k in z.files if k != "tree"}
            doc = json.loads(str(z["tree"][()]))
        if not isinstance(doc, dict) or doc.get("format") != FORMAT:
            raise ValueError("is not a liquefy plain-data file (no liquefy format entry)")
        return _decode(doc["value"], arrays)
    except (zipfile.BadZipFile, EOFError, KeyError, TypeError, ValueError, AttributeError, RecursionError,
            zlib.error, RuntimeError, NotImplementedError) as exc:   # damaged zip headers raise the last two
        own = isinstance(exc, ValueError) and str(exc).startswith(("is ", "holds", "lacks", "names", "gives"))
        why = str(exc) if own else f"is truncated or malformed ({type(exc).__name__}: {str(exc)[:120]})"
        raise CorruptFile(f"{path} {why}") from None
