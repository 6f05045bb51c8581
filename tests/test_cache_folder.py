"""Compiled code goes to the user's cache folder, so that a reinstall keeps it, unless the user says
otherwise (``NUMBA_CACHE_DIR``, ``LIQUEFY_KERNEL_DIR``)."""
import os
import subprocess
import sys
from pathlib import Path

import pytest

from liquefy import cache_folder
from liquefy.effects import generate

ROOT = Path(__file__).resolve().parents[1]
#: XDG_CACHE_HOME is the rule on Linux; macOS and Windows have fixed folders
LINUX = pytest.mark.skipif(sys.platform in ("win32", "darwin"), reason="XDG_CACHE_HOME is the Linux rule")


def _env(tmp_path, **extra):
    env = {k: v for k, v in os.environ.items() if k not in ("NUMBA_CACHE_DIR", "LIQUEFY_KERNEL_DIR")}
    return {**env, "XDG_CACHE_HOME": str(tmp_path), "PYTHONPATH": str(ROOT), **extra}


def _numba_cache_dir(env) -> str:
    out = subprocess.run([sys.executable, "-c", "import liquefy, numba; print(numba.config.CACHE_DIR)"],
                         env=env, capture_output=True, text=True, check=True)
    return out.stdout.strip()


@LINUX
def test_numba_caches_in_the_user_folder_when_nothing_is_set(tmp_path):
    assert _numba_cache_dir(_env(tmp_path)) == str(tmp_path / "liquefy" / "numba")


@LINUX
def test_numba_is_pointed_there_even_when_imported_first(tmp_path):
    out = subprocess.run([sys.executable, "-c", "import numba, liquefy; print(numba.config.CACHE_DIR)"],
                         env=_env(tmp_path), capture_output=True, text=True, check=True)
    assert out.stdout.strip() == str(tmp_path / "liquefy" / "numba")


def test_a_user_setting_is_kept(tmp_path):
    mine = tmp_path / "mine"
    assert _numba_cache_dir(_env(tmp_path, NUMBA_CACHE_DIR=str(mine))) == str(mine)


def test_an_unwritable_cache_folder_leaves_numba_its_own_choice(tmp_path, monkeypatch):
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    monkeypatch.delenv("NUMBA_CACHE_DIR", raising=False)
    monkeypatch.setattr(cache_folder, "user_cache", lambda: blocker / "liquefy")
    cache_folder.use_user_cache()
    assert "NUMBA_CACHE_DIR" not in os.environ


def test_the_kernel_files_go_to_the_user_folder_unless_set(tmp_path, monkeypatch):
    monkeypatch.delenv("LIQUEFY_KERNEL_DIR", raising=False)
    monkeypatch.setattr(generate, "user_cache", lambda: tmp_path / "liquefy")
    assert generate._kernel_dir() == tmp_path / "liquefy" / "kernels"
    monkeypatch.setenv("LIQUEFY_KERNEL_DIR", str(tmp_path / "k"))
    assert generate._kernel_dir() == tmp_path / "k"
