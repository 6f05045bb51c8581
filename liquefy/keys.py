"""The reference of every config key of a test kind (``liquefy keys [KIND]``), and the echo of a
parsed config with its units (the log of ``liquefy run`` and ``meta.json``'s ``inputs``).

Both are generated from what the runner checks a config against, so they cannot drift from it:
the kind's section dataclasses (:attr:`liquefy.protocols.ProtocolSpec.sections`, fields declared
with :func:`liquefy.options.option`), :class:`liquefy.options.TestSection`, the ``[model]`` slots
(:data:`liquefy.options.MODEL_KEYS`) and the parameters of every registered contact sub-model
(:mod:`liquefy.effects`).
"""
from __future__ import annotations

import dataclasses
import math
import re

from . import effects, protocols
from .effects.base import SLOT_MEANING
from .laws import ContactModel
from .options import MODEL_KEYS, TestSection, describe
from .units import format_quantity

UNITS_NOTE = ('A key with a unit takes a number in that unit (SI; degrees for *_deg keys; "-" is a fraction, '
              '0.01 = 1 %) or a string with its unit: sigma3 = "100 kPa", gamma_amp = "0.08 %", young = "500 MPa".')


def _range(lo, hi, lo_open, hi_open) -> str:
    return f"{'(' if lo_open else '['}{lo:g}, {hi:g}{')' if hi_open else ']'}"


def _option_rows(section: str, cls) -> list[dict]:
    out = []
    for r in describe(cls):
        allowed = r["range"] or (f"one of {r['choices']}" if r["choices"] else "")
        meaning = r["doc"]
        p = r["plausible"]
        if p is not None:
            lo = "" if p.low is None else format_quantity(p.low, r["unit"])
            hi = "" if p.high is None else format_quantity(p.high, r["unit"])
            span = f"in {lo} .. {hi}" if lo and hi else f"at most {hi}" if hi else f"at least {lo}"
            meaning += f" (a bare number must be {span}; see [test] allow_implausible)"
        out.append({"section": section, "key": r["key"], "type": r["type"] or "", "unit": r["unit"],
                    "default": r["default"], "allowed": allowed, "meaning": meaning,
                    "required": section == "test" and r["key"] == "kind"})
    return out


def _model_rows() -> list[dict]:
    reg = effects.registry()
    default = ContactModel()
    out = []
    for key in MODEL_KEYS:
        if key == "params":
            continue
        out.append({"section": "model", "key": key, "type": "str", "unit": "", "default": getattr(default, key),
                    "allowed": f"one of {sorted(reg[key])}", "meaning": SLOT_MEANING.get(key, ""),
                    "required": False})
    for slot, models in reg.items():
        for name, e in models.items():
            for p in e.params:
                out.append({"section": "model.params", "key": p.name, "type": "float", "unit": p.unit,
                            "default": p.default, "allowed": _range(p.low, p.high, p.low_open, p.high_open),
                            "meaning": f"{p.meaning} ({slot} = {name!r})", "required": False})
    return out


def rows(kind: str) -> list[dict]:
    """Every key a config of ``kind`` may hold, in config order ([test], [sample], [model],
    [model.params], then the kind's other sections): dicts with section, key, type, unit,
    default, allowed (range or choices), meaning, required."""
    spec = protocols.get(kind)
    out = _option_rows("test", TestSection)
    names = list(spec.sections)
    at = names.index("sample") + 1 if "sample" in names else 0
    for name in names[:at]:
        out += _option_rows(name, spec.sections[name])
    out += _model_rows()
    for name in names[at:]:
        out += _option_rows(name, spec.sections[name])
    return out


def _default_text(row) -> str:
    if row["required"]:
        return "(required)"
    d = row["default"]
    if d is None:
        return "-"
    if isinstance(d, str):
        return repr(d)
    if isinstance(d, list):
        return "[" + ", ".join(format_quantity(v, row["unit"]) for v in d) + "]"
    if isinstance(d, float) and math.isinf(d):
        return "inf"
    return format_quantity(d, row["unit"] if row["section"] != "model.params" or row["unit"] != "-" else "")


def _plain(doc: str | None, section: str) -> str:
    """The first line of a docstring without reST markup or a leading "[section]:"."""
    first = (doc or "").strip().splitlines()[0] if (doc or "").strip() else ""
    first = re.sub(r":\w+:`~?([^`]+)`", r"\1", first).replace("``", "")
    return re.sub(rf"^\[{re.escape(section)}\]:\s*", "", first)


def reference(kind: str) -> str:
    """``liquefy keys KIND``: the kind, then one block per section, one line per key with its type,
    unit, default, allowed range or choices and meaning."""
    spec = protocols.get(kind)
    alias = f" (alias of {spec.kind})" if kind != spec.kind else (
        f" (alias: {', '.join(spec.aliases)})" if spec.aliases else "")
    table = rows(kind)
    lines = [f"{kind}{alias}: {spec.description}; dimensions {', '.join(f'{d}D' for d in spec.dims)}",
             UNITS_NOTE, "Every key is optional except [test] kind; unknown sections and keys are errors."]
    head = ("key", "type", "unit", "default", "allowed", "meaning")
    cells = [(r["key"], r["type"], r["unit"], _default_text(r), r["allowed"], r["meaning"]) for r in table]
    width = [max(len(h), *(len(c[i]) for c in cells)) for i, h in enumerate(head[:-1])]
    docs = {"test": TestSection.__doc__, "model": "the contact law, one sub-model per slot",
            "model.params": "parameters of the sub-models (only those of the chosen ones are allowed)",
            **{n: c.__doc__ for n, c in spec.sections.items()}}
    section = None
    for r, c in zip(table, cells):
        if r["section"] != section:
            section = r["section"]
            lines += ["", f"[{section}]  {_plain(docs.get(section), section)}".rstrip(),
                      "  " + "  ".join(h.ljust(w) for h, w in zip(head, width)) + "  " + head[-1]]
        lines.append("  " + "  ".join(x.ljust(w) for x, w in zip(c, width)) + "  " + c[-1])
    return "\n".join(lines)


def kinds_list() -> str:
    """``liquefy keys`` without a kind: every registered kind (and alias) in one line each."""
    lines = []
    for name in protocols.kinds():
        spec = protocols.get(name)
        alias = f" (alias of {spec.kind})" if name != spec.kind else ""
        lines.append(f"{name}{alias}: {spec.description}")
    lines.append("liquefy keys KIND: every section and key of that kind, with type, unit, default and range")
    return "\n".join(lines)


# ------------------------------------------------------------------------------------ echo of a config
def inputs(spec, parsed: dict) -> dict:
    """What a run was given, with units, for meta.json: {section: {key: {"value", "unit", "text",
    "meaning"}}} for every key of every section (defaults included) of a parsed config
    (:meth:`ProtocolSpec.parse`), and [model] with its slots and every parameter in force."""
    out = {}
    for name, obj in parsed.items():
        if name in ("model", "law"):   # the law: the [model] section as a ContactModel, below
            continue
        meta = {f.name: f.metadata for f in dataclasses.fields(obj)}
        out[name] = {k: _entry(getattr(obj, k), m.get("unit", ""), m.get("doc", "")) for k, m in meta.items()}
    model = parsed.get("law") or ContactModel.from_dict(parsed.get("model", {}))
    params = {p.name: p for e in model.sub_models().values() for p in e.params}
    out["model"] = {slot: _entry(name, "", SLOT_MEANING.get(slot, "")) for slot, name in model.names().items()}
    out["model"]["params"] = {k: _entry(v, params[k].unit, params[k].meaning, percent=False)
                              for k, v in model.params.items()}
    return out


def _entry(value, unit, meaning, percent=True) -> dict:
    shown = unit if percent or unit != "-" else ""
    return {"value": value, "unit": unit, "text": format_quantity(value, shown) if value is not None else "None",
            "meaning": meaning}


def echo(cfg: dict, parsed: dict, notes: dict | None = None) -> list[str]:
    """One line per section of the keys the config sets, as they were read (with units):
    ``[sample] n = 100, seed = 3, p0 = 30 kPa, compaction_friction_deg = 1 deg``. notes:
    {(section, key): text} shown after a key's value (e.g. that a command-line option overrides it)."""
    notes = notes or {}
    lines = []
    for name, obj in parsed.items():
        if name == "law":   # the [model] section as a ContactModel: echoed as [model]
            continue
        given = {k: v for k, v in (cfg.get(name) or {}).items() if (name, k) != ("test", "kind")}
        if name == "model":
            if not given:
                continue
            model = ContactModel.from_dict(obj)
            units = {p.name: p.unit for e in model.sub_models().values() for p in e.params}
            slots = [f"{k} = {v}" for k, v in given.items() if k != "params"]
            ps = [f"{k} = {format_quantity(model.params[k], units.get(k, '').replace('-', ''))}"
                  for k in given.get("params", {})]
            lines.append("[model] " + ", ".join(slots + ps))
            continue
        meta = {f.name: f.metadata for f in dataclasses.fields(obj)}
        parts = []
        for k in given:
            v = getattr(obj, k)
            unit = meta[k].get("unit", "")
            text = ("[" + ", ".join(format_quantity(x, unit) for x in v) + "]" if isinstance(v, list)
                    else format_quantity(v, unit) if not isinstance(v, str) else v)
            parts.append(f"{k} = {text}" + (f" {notes[(name, k)]}" if (name, k) in notes else ""))
        if parts:
            lines.append(f"[{name}] " + ", ".join(parts))
    return lines


__all__ = ["rows", "reference", "kinds_list", "inputs", "echo"]
