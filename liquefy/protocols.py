"""The registry of laboratory tests: ``liquefy run`` and the calibration loop find test kinds here.

A protocol module registers a :class:`ProtocolSpec` with :func:`register`: its kind (and aliases),
the dataclass of its parameters (``config_class``, the ``[loading]`` section of a TOML config, see
:mod:`liquefy.options`), the dataclasses of its other sections, the function that runs a whole
config (sample preparation, test, plots) and the one that runs the test in-process on a prepared
sample. Look-up::

    from liquefy import protocols
    spec = protocols.get("drained_triaxial")       # aliases work: "triaxial"
    spec.config_class                              # the [loading] dataclass (keys, defaults, ranges)
    spec.run(cfg, outdir)                          # a whole TOML config (dict), as `liquefy run`
    h = spec.history(sim, sigma3=2e5)              # in-process on a prepared sample: {column: array}
    spec.features                                  # the history columns of the result

Every kind, liquefy's own (``liquefy.cyclic``, ``liquefy.compression``, ``src3d.triaxial``, ...) and a
third-party package's alike, is found through the Python entry points of the group
``liquefy.protocols`` (``[project.entry-points."liquefy.protocols"]`` in pyproject.toml; a value is
a module path, importing it registers its kinds), without the engine importing any protocol
package: :func:`get` imports the module that provides a kind only when the kind is asked for. A
test kind is one module and its entry-point line; its ``adapter`` (:mod:`liquefy.adapters`) is what
the calibration loop asks of it.
"""
from __future__ import annotations

import importlib
from dataclasses import dataclass, field
from typing import Callable

ENTRY_POINT_GROUP = "liquefy.protocols"

_REGISTRY: dict[str, "ProtocolSpec"] = {}
_ALIASES: dict[str, str] = {}


@dataclass(frozen=True)
class ProtocolSpec:
    """One registered test kind.

    kind: its name in ``[test] kind``; config_class: the dataclass of its parameters (the
    ``[loading]`` section); sections: {section name: dataclass} of every section the TOML config
    may have besides ``[model]`` (always accepted: the contact law) and ``[test]``;
    run_config: callable(cfg: dict, outdir, sections: dict) -> result (sample preparation, test,
    plots), ``sections`` the config as :meth:`parse` gave it (parsed once, by the caller);
    run_sample: callable(sim, loading: config_class, outdir=None, progress=False) -> result with
    a ``history`` dict of arrays; features: the history columns; dims: sample dimensions it
    accepts; aliases: other accepted kind names; description: one line; adapter: the
    calibration loop's view of the kind (:class:`liquefy.adapters.LoopAdapter`; None: the loop
    does not compare tests of this kind).
    """

    kind: str
    config_class: type
    run_config: Callable
    run_sample: Callable
    features: tuple
    sections: dict = field(default_factory=dict)
    dims: tuple = (2, 3)
    aliases: tuple = ()
    description: str = ""
    adapter: object = None

    def run(self, cfg: dict, outdir, sections: dict | None = None):
        """Run a whole TOML config (a dict as :func:`liquefy.config.load` gives) into ``outdir``,
        every Simulation of it under ``[engine] timestep_rule`` (absent: the default rule).
        ``sections``: the config as :meth:`parse` gave it (None: parsed here); the protocol gets
        these typed sections and never parses the config again."""
        from .simulation import using_timestep_rule
        sections = self.parse(cfg) if sections is None else sections
        with using_timestep_rule((cfg.get("engine") or {}).get("timestep_rule")):
            return self.run_config(cfg, outdir, sections)

    def run_on_sample(self, sim, loading=None, *, outdir=None, progress: bool = False, **overrides):
        """Run the test in-process on the prepared sample ``sim``; ``loading`` is a ``config_class``
        instance, a dict of its keys, or None (defaults), ``overrides`` change single keys.
        Returns the protocol's result object (``.history``: {column: (K,) array})."""
        return self.run_sample(sim, self.loading(loading, **overrides), outdir=outdir, progress=progress)

    def history(self, sim, loading=None, **overrides) -> dict:
        """:meth:`run_on_sample` without output or progress bar; returns {column: (K,) array} of a
        test that ran to its end (a Ctrl-C'd one raises, see :func:`raise_if_interrupted`)."""
        return raise_if_interrupted(self.run_on_sample(sim, loading, **overrides)).history

    def loading(self, loading=None, **overrides):
        """A ``config_class`` instance from an instance, a dict or None, with ``overrides``."""
        if isinstance(loading, self.config_class):
            return loading.replace(**overrides) if overrides else loading
        return self.config_class.from_section(loading, **overrides)

    def allowed(self) -> dict:
        """{section: set of keys} a TOML config of this kind may contain."""
        from .options import MODEL_KEYS, TestSection
        out = {"test": set(TestSection.keys()), "model": set(MODEL_KEYS)}
        out.update({name: set(cls.keys()) for name, cls in self.sections.items()})
        return out

    def parse(self, cfg: dict) -> dict:
        """Check a config against this kind's sections; returns {section: dataclass instance} (the
        model section as a dict, its params converted to their units). Unknown sections and keys,
        values out of range and (unless ``[test] allow_implausible = true``) bare numbers implausible
        for their unit (:meth:`liquefy.options.Options.implausible`) are errors. ``law``: the
        :class:`liquefy.laws.ContactModel` of the ``[model]`` section, built once here."""
        from .laws import ContactModel
        from .options import TestSection, check_model_table
        check_sections(cfg, self.allowed())
        test = TestSection.from_section(cfg.get("test"))
        model = check_model_table(cfg.get("model"))
        law = ContactModel.from_dict(model)  # names and ranges of the contact law, before any work is done
        parsed = {"test": test, "model": model, "law": law}
        for name, cls in self.sections.items():
            parsed[name] = cls.from_section(cfg.get(name), check_plausible=not test.allow_implausible)
        return parsed


def raise_if_interrupted(result):
    """``result``, unless its test was stopped by Ctrl-C / SIGTERM, which raises KeyboardInterrupt.

    The driver ends an interrupted test cleanly and returns its partial history, which is right for
    a user at a terminal but wrong for a caller that caches results by their inputs (the calibration
    loop, a study): a partial curve would be stored as the finished test.
    """
    if getattr(result, "stopped_because", None) == "interrupted":
        raise KeyboardInterrupt("the test was interrupted (Ctrl-C or SIGTERM): its partial result is not kept")
    return result


def check_sections(cfg: dict, allowed: dict) -> None:
    """Unknown sections and keys are errors that list what is allowed."""
    if not isinstance(cfg, dict):
        raise ValueError(f"a config must be a table of sections, got {cfg!r}")
    from .errors import did_you_mean
    for sec, keys in cfg.items():
        if sec not in allowed:
            raise ValueError(f"unknown config section [{sec}];{did_you_mean(sec, allowed)} sections are "
                             f"{sorted(allowed)}")
        if not isinstance(keys, dict):
            raise ValueError(f"[{sec}] must be a table, got {sec} = {keys!r}")
        bad = sorted(set(keys) - set(allowed[sec]))
        if bad:
            raise ValueError(f"unknown key(s) {bad} in [{sec}];{did_you_mean(bad, allowed[sec])} "
                             f"allowed: {sorted(allowed[sec])}")


def register(spec: ProtocolSpec) -> ProtocolSpec:
    """Add a test kind (and its aliases) to the registry; re-registering the same kind replaces it."""
    for name in (spec.kind, *spec.aliases):
        owner = _ALIASES.get(name)
        if name in _REGISTRY and name != spec.kind or owner is not None and owner != spec.kind:
            raise ValueError(f"protocol kind {name!r} is already registered")
    _REGISTRY[spec.kind] = spec
    for a in spec.aliases:
        _ALIASES[a] = spec.kind
    return spec


def _entry_points() -> dict:
    from importlib.metadata import entry_points
    return {ep.name: ep.value for ep in entry_points(group=ENTRY_POINT_GROUP)}


def _load(kind: str) -> None:
    path = _entry_points().get(kind)
    if path is not None:
        importlib.import_module(path.split(":")[0])


def get(kind: str) -> ProtocolSpec:
    """The spec of a test kind (or of an alias); imports the module that provides it if needed.
    Raises ValueError naming the kind and the known ones."""
    if kind not in _REGISTRY and kind not in _ALIASES:
        _load(kind)
    name = _ALIASES.get(kind, kind)
    if name not in _REGISTRY:
        from .errors import did_you_mean
        known = kinds()
        raise ValueError(f"[test] kind = {kind!r} is not a registered test kind;{did_you_mean(str(kind), known)} "
                         f"known kinds: {known}")
    return _REGISTRY[name]


def kinds(load: bool = True) -> list[str]:
    """Every kind name and alias (with ``load``: after importing every known provider module)."""
    if load:
        for name in _entry_points():
            if name not in _REGISTRY and name not in _ALIASES:
                try:
                    _load(name)
                except ImportError:
                    pass
    return sorted({*_REGISTRY, *_ALIASES})
