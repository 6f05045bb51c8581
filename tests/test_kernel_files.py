"""A generated kernel file is imported only when it holds exactly the source it is named for.

The files live in folders others can write to (``$LIQUEFY_KERNEL_DIR``, the user's cache
``~/.cache/liquefy/kernels``); an edited, truncated or planted one is written anew with a message,
and its code never runs. Importing the kernel module compiles nothing (numba compiles at the first
call), so these tests are quick.
"""
import hashlib
import sys

import pytest

from liquefy.effects import generate


@pytest.fixture
def kernel_dir(tmp_path, monkeypatch):
    """A fresh kernel folder and empty in-process caches, so that kernels() goes to the file."""
    monkeypatch.setenv("LIQUEFY_KERNEL_DIR", str(tmp_path))
    monkeypatch.setattr(generate, "_loaded", {})
    monkeypatch.setattr(generate, "_by_version", {})
    before = set(sys.modules)
    yield tmp_path
    for name in set(sys.modules) - before:
        if name.startswith("liquefy_kernels_"):
            del sys.modules[name]


def _fresh(monkeypatch):
    monkeypatch.setattr(generate, "_loaded", {})
    monkeypatch.setattr(generate, "_by_version", {})


def test_a_missing_file_is_written_and_imported_quietly(kernel_dir, capfd):
    module = generate.kernels()
    (path,) = kernel_dir.glob("kernels_*.py")
    assert path.read_text() == generate.kernel_source()
    assert module.__file__ == str(path) and callable(module.pair_force)
    assert capfd.readouterr().err == ""


@pytest.mark.parametrize("damage", ["planted", "truncated", "edited"])
def test_a_file_that_differs_from_its_source_is_rewritten_never_imported(kernel_dir, monkeypatch, capfd, damage):
    generate.kernels()
    (path,) = kernel_dir.glob("kernels_*.py")
    good = path.read_text()
    marker = kernel_dir / "ran.txt"
    planted = f"open({str(marker)!r}, 'w').write('planted code ran')\n"
    path.write_text({"planted": planted + good, "truncated": good[: len(good) // 2],
                     "edited": good.replace("fntot = fn\n", "fntot = 2.0 * fn\n")}[damage])
    assert path.read_text() != good
    _fresh(monkeypatch)
    module = generate.kernels()
    err = capfd.readouterr().err
    assert not marker.exists()  # the planted line never ran
    assert path.read_text() == good and module.__file__ == str(path)
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"liquefy: the generated kernel file {path} does not match")
    assert hashlib.sha256(good.encode()).hexdigest()[:12] in lines[0] and "writing it anew" in lines[0]
    # and the next session finds it whole: no message
    _fresh(monkeypatch)
    generate.kernels()
    assert capfd.readouterr().err == ""


def test_a_stale_bytecode_file_beside_it_is_not_run(kernel_dir, monkeypatch):
    """The checked text is what runs: not a .pyc planted next to the file with its stamp."""
    import importlib.util
    import py_compile

    generate.kernels()
    (path,) = kernel_dir.glob("kernels_*.py")
    marker = kernel_dir / "ran.txt"
    # bytecode of a planted module where the import system looks, marked to be used unchecked
    fake = kernel_dir / "fake.py"
    fake.write_text(f"open({str(marker)!r}, 'w').write('bytecode ran')\n")
    pyc = importlib.util.cache_from_source(str(path))
    py_compile.compile(str(fake), cfile=pyc, invalidation_mode=py_compile.PycInvalidationMode.UNCHECKED_HASH)
    _fresh(monkeypatch)
    generate.kernels()
    assert not marker.exists()


def test_a_damaged_file_that_cannot_be_rewritten_is_refused(kernel_dir, monkeypatch):
    generate.kernels()
    (path,) = kernel_dir.glob("kernels_*.py")
    path.write_text("raise SystemExit('planted')\n")

    def denied(self, target):
        raise PermissionError(13, "Permission denied")

    monkeypatch.setattr(generate.Path, "replace", denied)  # (root may write anywhere: fail the write itself)
    _fresh(monkeypatch)
    with pytest.raises(RuntimeError, match=f"cannot write the generated kernel file {path} "
                                           r"\(Permission denied\); set LIQUEFY_KERNEL_DIR"):
        generate.kernels()
    assert not list(kernel_dir.glob("*.tmp"))


def test_a_models_kernel_file_compiles_in_its_own_effects_only(kernel_dir):
    """Simulation.kernels: the file of a model's effects imports no other effect module, has no
    branch for another sub-model, and another effect set is another file (its hash names the set)."""
    from liquefy import effects
    from liquefy.laws import ContactModel

    plain = ContactModel()
    rolling = plain.with_effect("rolling", "rolling")
    own = generate.kernel_source(generate.effect_set(plain.names()))
    every = generate.kernel_source()
    imported = {line.split()[1] for line in own.splitlines() if line.startswith("import liquefy.effects.")}
    assert imported == {effects.get(slot, name).module.__name__ for slot, name in plain.names().items()
                        if name != "none"}
    assert "import liquefy.effects.rolling" in every and "import liquefy.effects.rolling" not in own
    assert len(own) < len(every)
    a, b, c = generate.kernels(plain.names()), generate.kernels(rolling.names()), generate.kernels()
    assert len({a.__file__, b.__file__, c.__file__}) == 3
    assert generate.kernels(plain.names()) is a
    # a slot left out takes its row's default, as in ContactModel
    assert generate.effect_set({"normal": "linear"}) == generate.effect_set(plain.names())


def test_an_effect_set_with_an_unknown_slot_or_sub_model_is_refused():
    with pytest.raises(ValueError, match=r"unknown slot\(s\) \['rollin'\]"):
        generate.effect_set({"rollin": "rolling"})
    with pytest.raises(ValueError, match="rolling = 'spin' is not a known sub-model"):
        generate.effect_set({"rolling": "spin"})
