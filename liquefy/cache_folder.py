"""Where liquefy keeps what it compiles: the user's cache folder, so that it survives reinstalls.

numba's ``cache=True`` writes its machine code into ``__pycache__`` beside each source file when
that is writable: in a pip install that is site-packages, which the next ``pip install`` replaces,
and the first run after it compiles everything again (minutes on a shared machine). With
``NUMBA_CACHE_DIR`` unset, :func:`use_user_cache` points it at ``<cache>/numba``, where
``<cache>`` is the platform's user cache folder (``$XDG_CACHE_HOME/liquefy`` or ``~/.cache/liquefy``
on Linux, ``~/Library/Caches/liquefy`` on macOS, ``%LOCALAPPDATA%\\liquefy`` on Windows). numba
keys its cache by the full path of each source file, so two clones or installs never share (or
overwrite) each other's entries. The generated kernel files go to ``<cache>/kernels``
(:mod:`liquefy.effects.generate`).
"""
from __future__ import annotations

import os
import sys
from pathlib import Path


def user_cache() -> Path:
    """The folder liquefy caches compiled code in (not created here)."""
    if sys.platform == "win32":
        base = os.environ.get("LOCALAPPDATA") or str(Path.home() / "AppData" / "Local")
    elif sys.platform == "darwin":
        base = str(Path.home() / "Library" / "Caches")
    else:
        base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "liquefy"


def use_user_cache() -> None:
    """Set ``NUMBA_CACHE_DIR`` to ``user_cache() / "numba"`` unless the user has set it (or that
    folder cannot be written).

    Called before any kernel is defined: numba picks a function's cache folder when the function is
    decorated. If numba was imported first, its configuration is read again so that it sees the
    folder (numba itself re-reads it only when it next compiles, after the decorations)."""
    if os.environ.get("NUMBA_CACHE_DIR"):
        return
    folder = user_cache() / "numba"
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError:
        return  # no writable home (a sandbox): numba keeps its own choice, beside the sources
    if not os.access(folder, os.W_OK):
        return
    os.environ["NUMBA_CACHE_DIR"] = str(folder)
    if "numba.core.config" in sys.modules:
        sys.modules["numba.core.config"].reload_config()
