"""Dotted key paths into a parsed TOML document (``tasks[0].trajectory.center``).

A key path is a ``.``-separated list of table keys, each optionally followed
by ``[k]`` indices into an array (of tables or of values), e.g.
``robot.design_rule.point_masses.joint2``, ``design_variables[1].upper``,
``robot.frames[2].position[1]``, ``solver.hessian``. Every step but the last
must exist in the document; the last key of a table may be new (a key the
file leaves at its default), which the problem-file loader then validates.
"""

from __future__ import annotations

import re
from typing import Any

from codesign_nlp.exceptions import SweepError

__all__ = [
    "KeyPath",
    "parse_key_path",
    "value_kind",
]

_SEGMENT = re.compile(r"^([A-Za-z0-9_-]+)((?:\[\d+\])*)$")
_INDEX = re.compile(r"\[(\d+)\]")


def value_kind(value: Any) -> str:
    """The TOML kind of a value: ``number``, ``boolean``, ``string``, ``array``, ``table``."""
    if isinstance(value, bool):
        return "boolean"
    if isinstance(value, (int, float)):
        return "number"
    if isinstance(value, str):
        return "string"
    if isinstance(value, list):
        return "array"
    if isinstance(value, dict):
        return "table"
    return type(value).__name__


class KeyPath:
    """A parsed key path: steps are table keys (str) and array indices (int).

    Args:
        text: The dotted path as written.
        steps: Its steps, in order.
    """

    def __init__(self, text: str, steps: tuple[str | int, ...]):
        self.text = text
        self.steps = steps

    def __repr__(self) -> str:
        return f"KeyPath({self.text!r})"

    def _where(self, n: int) -> str:
        """The path text of the first n steps."""
        out = ""
        for step in self.steps[:n]:
            out += f"[{step}]" if isinstance(step, int) else (f".{step}" if out else step)
        return out or "(top level)"

    def _container(self, document: dict) -> Any:
        """The table or array holding the last step (every step before it must exist)."""
        node: Any = document
        for n, step in enumerate(self.steps[:-1]):
            node = self._step(node, step, n)
        return node

    def _step(self, node: Any, step: str | int, n: int) -> Any:
        if isinstance(step, int):
            if not isinstance(node, list):
                raise SweepError(f"key '{self.text}': {self._where(n)} is a {value_kind(node)}, not an array")
            if step >= len(node):
                raise SweepError(f"key '{self.text}': {self._where(n)} has {len(node)} entries, no [{step}]")
            return node[step]
        if not isinstance(node, dict):
            raise SweepError(f"key '{self.text}': {self._where(n)} is a {value_kind(node)}, not a table")
        if step not in node:
            raise SweepError(f"key '{self.text}': '{step}' does not exist in {self._where(n)} "
                             f"(keys: {sorted(node)})")
        return node[step]

    def exists(self, document: dict) -> bool:
        """Whether the whole path is present in the document."""
        try:
            self.get(document)
        except SweepError:
            return False
        return True

    def get(self, document: dict) -> Any:
        """The value at the path.

        Raises:
            SweepError: a step that does not exist (naming it and the keys there).
        """
        container = self._container(document)
        return self._step(container, self.steps[-1], len(self.steps) - 1)

    def check_settable(self, document: dict) -> None:
        """Raise unless :meth:`set` can write the path (its container exists; an index is in range)."""
        container = self._container(document)
        last = self.steps[-1]
        if isinstance(last, int) or not isinstance(container, dict):
            self._step(container, last, len(self.steps) - 1)

    def set(self, document: dict, value: Any) -> None:
        """Write value at the path, in place (the last table key may be new).

        Raises:
            SweepError: a missing step before the last, an index out of range.
        """
        self.check_settable(document)
        self._container(document)[self.steps[-1]] = value


def parse_key_path(text: Any) -> KeyPath:
    """Parse a dotted key path.

    Raises:
        SweepError: not a string, empty, or a malformed segment.
    """
    if not isinstance(text, str) or not text:
        raise SweepError(f"a key path must be a non-empty string, got {text!r}")
    steps: list[str | int] = []
    for segment in text.split("."):
        match = _SEGMENT.match(segment)
        if match is None:
            raise SweepError(f"key '{text}': malformed segment '{segment}' (expected name or name[k])")
        steps.append(match.group(1))
        steps.extend(int(k) for k in _INDEX.findall(match.group(2)))
    return KeyPath(text, tuple(steps))
