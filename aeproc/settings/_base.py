"""The machinery every settings object shares: TOML tables, flat options, validation.

A settings object is a small frozen dataclass. Its fields are either values (numbers,
strings, tuples) or other settings objects (sub-tables). Three views of one object, each
one to one with the others:

- the object itself (validated once, in ``__post_init__``);
- :meth:`Settings.to_dict` / :meth:`Settings.from_dict`: nested dicts that map onto TOML
  tables (a sub-settings field is a sub-table; a field that is ``None`` is left out,
  because TOML has no null: every field that may be ``None`` defaults to ``None``, so
  leaving it out gives it back);
- :meth:`Settings.options` / :meth:`Settings.with_options`: the flat keyword view
  (``hdt_s=2e-4``), where every leaf field has a name unique across the whole tree.
  This is what the Python faces (``detect(st, hdt_s=2e-4)``) and the command line
  (``--hdt-s 2e-4``) speak.

Written by hand (not pydantic or attrs-converters): the rules are few, and a one-line error
that names the table, the key, the value and what is allowed is the point.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import types
import typing
from collections.abc import Mapping
from typing import Any, ClassVar, Self

from aeproc.core.errors import AeprocError

__all__ = ["Settings", "finite", "non_negative", "optional", "positive", "positive_int"]


class Settings:
    """Mix-in of the frozen settings dataclasses (see the module docstring)."""

    #: Help text of each leaf field, for docs and the command line (``field -> text``).
    HELP: ClassVar[dict[str, str]] = {}

    # ------------------------------------------------------------------ TOML tables
    def to_dict(self) -> dict[str, Any]:
        """Nested plain dict (TOML-ready): sub-settings as sub-tables, ``None`` left out."""
        out: dict[str, Any] = {}
        for f in dataclasses.fields(self):  # type: ignore[arg-type]
            v = getattr(self, f.name)
            if v is None:
                continue
            out[f.name] = _plain(v)
        return out

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], *, where: str = "") -> Self:
        """Build from :meth:`to_dict`'s form; unknown keys are an error naming them."""
        where = where or cls.__name__
        if not isinstance(data, Mapping):
            raise AeprocError(f"{where} must be a table, got {data!r}")
        names = {f.name: f for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
        unknown = sorted(set(data) - set(names))
        if unknown:
            raise AeprocError(
                f"{where}: unknown key {unknown[0]!r}; allowed: {', '.join(sorted(names))}"
            )
        kw: dict[str, Any] = {}
        for key, value in data.items():
            sub = _settings_type(cls, key)
            kw[key] = sub.from_dict(value, where=f"{where}.{key}") if sub else value
        try:
            return cls(**kw)
        except AeprocError as exc:
            raise AeprocError(f"{where}: {exc}") from None

    # ------------------------------------------------------------------ flat options
    @classmethod
    def option_names(cls) -> dict[str, tuple[str, ...]]:
        """Flat option name -> path of field names down the tree (``hdt_s -> (hits, hdt_s)``)."""
        out: dict[str, tuple[str, ...]] = {}
        for f in dataclasses.fields(cls):  # type: ignore[arg-type]
            sub = _settings_type(cls, f.name)
            if sub is None:
                out[f.name] = (f.name,)
                continue
            for name, path in sub.option_names().items():
                out[name] = (f.name, *path)
        return out

    def options(self) -> dict[str, Any]:
        """The flat view: every leaf field by its unique name (``None`` included)."""
        out = {}
        for name, path in self.option_names().items():
            v: Any = self
            for p in path:
                v = getattr(v, p)
            out[name] = _plain(v)
        return out

    def with_options(self, **options: Any) -> Self:
        """A copy with leaf fields replaced by flat name; unknown names are an error."""
        names = self.option_names()
        unknown = sorted(set(options) - set(names))
        if unknown:
            raise AeprocError(
                f"unknown option {unknown[0]!r} of {type(self).__name__}; allowed: "
                f"{', '.join(sorted(names))}"
            )
        tree: dict[str, Any] = {}
        for name, value in options.items():
            node = tree
            *heads, leaf = names[name]
            for h in heads:
                node = node.setdefault(h, {})
            node[leaf] = value
        return self._replaced(tree)

    def _replaced(self, tree: Mapping[str, Any]) -> Self:
        kw = {}
        for key, value in tree.items():
            cur = getattr(self, key)
            kw[key] = cur._replaced(value) if isinstance(value, dict) else value
        return self._replace_fields(**kw)

    def _replace_fields(self, **kw: Any) -> Self:
        """``dataclasses.replace``; subclasses may clear fields that exclude the new ones."""
        return dataclasses.replace(self, **kw)  # type: ignore[type-var]

    @classmethod
    def help(cls, name: str) -> str:
        """Help text of flat option ``name`` (with its default), for the command line."""
        *heads, leaf = cls.option_names()[name]
        owner: Any = cls
        for h in heads:
            owner = _settings_type(owner, h)
        default = {f.name: f for f in dataclasses.fields(owner)}[leaf].default
        text = owner.HELP.get(leaf, leaf)
        return f"{text} (default: {default})" if default is not None else text


def _plain(v: Any) -> Any:
    if isinstance(v, Settings):
        return v.to_dict()
    if isinstance(v, tuple):
        return [_plain(x) for x in v]
    if isinstance(v, Mapping):
        return {k: _plain(x) for k, x in v.items()}
    return v


#: ``typing.get_type_hints`` per class, cached: it re-evaluates every string annotation on
#: each call, and building the command-line parser asks ~15 000 times (4-8 s uncached).
_hints = functools.cache(typing.get_type_hints)


def _settings_type(cls: type, name: str) -> type[Settings] | None:
    """The Settings class of field ``name`` of ``cls``, or None for a value field."""
    hints = _hints(cls)
    t = hints.get(name)
    if isinstance(t, type) and issubclass(t, Settings):
        return t
    return None


def frozen_mapping(d: Mapping[str, Any]) -> types.MappingProxyType:
    """A read-only view of a copy of ``d`` (for mapping fields of frozen settings)."""
    return types.MappingProxyType(dict(d))


# ---------------------------------------------------------------------- value checks
# Messages follow the project's style (models/_checks.py): name, bound with unit, value.
def _num(name: str, value: Any, bound: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise AeprocError(f"{name} must be a number, got {value!r}")
    v = float(value)
    if not math.isfinite(v):
        raise AeprocError(f"{name} must be finite{bound}, got {v!r}")
    return v


def _bound(op: str, unit: str) -> str:
    return f" and {op}" + (f" {unit}" if unit else "")


def finite(name: str, value: Any, *, unit: str = "", lo: float = -math.inf,
           hi: float = math.inf) -> float:
    """``value`` as a float, finite and within ``[lo, hi]``, else an error naming it."""
    v = _num(name, value, "")
    if not lo <= v <= hi:
        u = f" {unit}" if unit else ""
        raise AeprocError(f"{name} must lie in [{lo:g}, {hi:g}]{u}, got {value!r}")
    return v


def positive(name: str, value: Any, *, unit: str = "") -> float:
    """``value`` as a float, finite and > 0."""
    v = _num(name, value, _bound("> 0", unit))
    if not v > 0:
        raise AeprocError(f"{name} must be finite{_bound('> 0', unit)}, got {v!r}")
    return v


def non_negative(name: str, value: Any, *, unit: str = "") -> float:
    """``value`` as a float, finite and ≥ 0."""
    v = _num(name, value, _bound("≥ 0", unit))
    if not v >= 0:
        raise AeprocError(f"{name} must be finite{_bound('≥ 0', unit)}, got {v!r}")
    return v


def positive_int(name: str, value: Any, *, minimum: int = 1) -> int:
    """``value`` as an int ≥ ``minimum`` (an integral float is accepted, a bool is not)."""
    ok = not isinstance(value, bool) and isinstance(value, int | float) and math.isfinite(
        value) and float(value).is_integer() and value >= minimum
    if not ok:
        raise AeprocError(f"{name} must be an integer ≥ {minimum}, got {value!r}")
    return int(value)


def optional(check: Any, name: str, value: Any, **kw: Any) -> Any:
    """``None``, or ``check(name, value, **kw)``."""
    return None if value is None else check(name, value, **kw)


def choice(name: str, value: Any, allowed: tuple[str, ...]) -> str:
    """``value`` if it is one of ``allowed``, else an error listing them."""
    if value not in allowed:
        raise AeprocError(f"Unknown {name} {value!r}, must be one of: {', '.join(allowed)}")
    return value


def set_field(obj: Any, name: str, value: Any) -> None:
    """Store a normalised value on a frozen dataclass (inside ``__post_init__`` only)."""
    object.__setattr__(obj, name, value)
