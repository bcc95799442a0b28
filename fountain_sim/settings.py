"""Declared settings: the one source of truth for every tunable value.

Each solver, effect, emitter and node declares its settings once, as ``Setting`` objects
(as SPlisHSPlasH components declare their parameters: name, description, range, read-only).
Scene validation, ``Simulation.set`` and the ROS parameter descriptors are all derived from
these declarations; no key, range or default is listed a second time anywhere else.

This module is plain Python (no ROS, no numba) so the engine and the nodes can both use it.
"""
from __future__ import annotations

import difflib
import math
from dataclasses import dataclass
from typing import Any, Iterable, Sequence

#: Value kinds a setting may have. ``float[]`` is a list of floats (fixed ``length`` or any).
KINDS = ("float", "int", "bool", "str", "float[]")


class SettingError(ValueError):
    """A value, key or scene entry was rejected. ``key`` names it, ``allowed`` says what is allowed."""

    def __init__(self, key: str, message: str, allowed: str = ""):
        self.key = key
        self.allowed = allowed
        text = f"{key}: {message}"
        if allowed:
            text += f" (allowed: {allowed})"
        super().__init__(text)


@dataclass(frozen=True)
class Setting:
    """One declared setting.

    key: dotted name, the same in scene files, ``sim.set`` and ROS parameters (``emitter.rate``).
    kind: one of ``KINDS``.
    default: value used when a scene does not give one.
    description: one line, with the SI unit in ``unit``.
    minimum/maximum: inclusive range for numbers (and for each element of a ``float[]``).
    length: exact element count of a ``float[]`` (None: any count >= min_length).
    choices: allowed values of a ``str`` setting (None: any string).
    live: True if it may change between steps; False if a change needs a reset (ROS read_only).
    """

    key: str
    kind: str
    default: Any
    description: str
    unit: str = ""
    minimum: float | None = None
    maximum: float | None = None
    length: int | None = None
    min_length: int = 1
    choices: tuple | None = None
    live: bool = True

    def __post_init__(self):
        if self.kind not in KINDS:
            raise ValueError(f"Setting {self.key}: kind {self.kind!r} not in {KINDS}")
        # The declared default must itself be valid: catches declaration typos at import.
        object.__setattr__(self, "default", self.validate(self.default))

    # ------------------------------------------------------------------ description
    def allowed(self) -> str:
        """Human-readable description of the allowed values, used in every error message."""
        if self.kind == "bool":
            return "true or false"
        if self.kind == "str":
            return " | ".join(self.choices) if self.choices else "a string"
        lo = "-inf" if self.minimum is None else _fmt(self.minimum)
        hi = "inf" if self.maximum is None else _fmt(self.maximum)
        unit = f" {self.unit}" if self.unit else ""
        if self.kind == "float[]":
            n = f"{self.length} numbers" if self.length else f"a list of at least {self.min_length} numbers"
            return f"{n}, each in [{lo}, {hi}]{unit}"
        what = "an integer" if self.kind == "int" else "a number"
        return f"{what} in [{lo}, {hi}]{unit}"

    # ------------------------------------------------------------------ validation
    def validate(self, value: Any) -> Any:
        """Return ``value`` coerced to this setting's kind, or raise ``SettingError``.

        Integers are accepted for float settings (``ros2 param set`` parses ``300`` as an
        integer); bools are never accepted as numbers; NaN and inf are rejected.
        """
        k = self.kind
        if k == "bool":
            if isinstance(value, bool):
                return value
            raise SettingError(self.key, f"expected a bool, got {_show(value)}", self.allowed())
        if k == "str":
            if not isinstance(value, str):
                raise SettingError(self.key, f"expected a string, got {_show(value)}", self.allowed())
            if self.choices and value not in self.choices:
                raise SettingError(self.key, f"unknown value {value!r}{_suggest(value, self.choices)}",
                                   self.allowed())
            return value
        if k == "float[]":
            if isinstance(value, (str, bytes)) or not isinstance(value, (Sequence, Iterable)):
                raise SettingError(self.key, f"expected a list of numbers, got {_show(value)}", self.allowed())
            items = list(value)
            if self.length is not None and len(items) != self.length:
                raise SettingError(self.key, f"expected {self.length} values, got {len(items)}", self.allowed())
            if len(items) < self.min_length:
                raise SettingError(self.key, f"expected at least {self.min_length} values, got {len(items)}",
                                   self.allowed())
            return [self._number(v, float, f"{self.key}[{i}]") for i, v in enumerate(items)]
        return self._number(value, int if k == "int" else float, self.key)

    def _number(self, value: Any, cast, label: str):
        if isinstance(value, bool) or not isinstance(value, (int, float)) and not _is_numpy_number(value):
            raise SettingError(label, f"expected {'an integer' if cast is int else 'a number'}, got {_show(value)}",
                               self.allowed())
        if cast is int:
            if isinstance(value, float) or _is_numpy_float(value):
                if not math.isfinite(value) or value != int(value):
                    raise SettingError(label, f"expected an integer, got {_show(value)}", self.allowed())
            v = int(value)
        else:
            v = float(value)
            if not math.isfinite(v):
                raise SettingError(label, f"must be finite, got {v}", self.allowed())
        if (self.minimum is not None and v < self.minimum) or (self.maximum is not None and v > self.maximum):
            raise SettingError(label, f"{_fmt(v)} is out of range", self.allowed())
        return v


class SettingGroup:
    """An ordered set of declarations with lookup, validation of a whole mapping, and suggestions."""

    def __init__(self, settings: Iterable[Setting]):
        self._by_key: dict[str, Setting] = {}
        for s in settings:
            if s.key in self._by_key:
                raise ValueError(f"setting {s.key} declared twice")
            self._by_key[s.key] = s

    def __iter__(self):
        return iter(self._by_key.values())

    def __len__(self):
        return len(self._by_key)

    def __contains__(self, key: str) -> bool:
        return key in self._by_key

    def keys(self) -> list[str]:
        return list(self._by_key)

    def get(self, key: str) -> Setting:
        """The declaration of ``key``; an unknown key raises ``SettingError`` with a suggestion."""
        try:
            return self._by_key[key]
        except KeyError:
            raise SettingError(key, f"unknown setting{_suggest(key, self._by_key)}",
                               ", ".join(self._by_key)) from None

    def validate(self, key: str, value: Any) -> Any:
        return self.get(key).validate(value)

    def defaults(self) -> dict[str, Any]:
        return {k: s.default for k, s in self._by_key.items()}


def suggestion(word: str, candidates: Iterable[str]) -> str:
    """'; did you mean X?' for the closest candidate, or '' (used for misspelt keys everywhere)."""
    return _suggest(word, candidates)


def _suggest(word: str, candidates: Iterable[str]) -> str:
    close = difflib.get_close_matches(str(word), list(candidates), n=1, cutoff=0.6)
    return f"; did you mean {close[0]!r}?" if close else ""


def _fmt(x: float) -> str:
    return f"{x:g}"


def _show(value: Any) -> str:
    text = repr(value)
    if len(text) > 60:
        text = text[:57] + "..."
    return f"{type(value).__name__} {text}"


def _is_numpy_number(value: Any) -> bool:
    try:
        import numpy as np
    except ImportError:  # pragma: no cover - numpy is a hard dependency
        return False
    return isinstance(value, (np.integer, np.floating)) and not isinstance(value, np.bool_)


def _is_numpy_float(value: Any) -> bool:
    try:
        import numpy as np
    except ImportError:  # pragma: no cover
        return False
    return isinstance(value, np.floating)
