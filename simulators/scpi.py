"""A small SCPI-1999 command interpreter for simulated instruments.

What it does as the standard says: headers match their short form (the upper-case letters of
`FREQuency`) or long form, case-insensitively; optional nodes are written in brackets
(`VOLTage[:AMPLitude]`); a message may hold several commands separated by `;`, each relative to
the path of the one before (`VOLT:UNIT VPP;OFFS 0` sets `VOLT:OFFS`), a leading `:` restarting at
the root and common commands (`*RST`) leaving the path alone; the answers of several queries
in one message come back on one line, joined by `;`. Errors go to a bounded queue read by
`SYSTem:ERRor?`.
"""

from __future__ import annotations

import itertools
import math
import re
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from decimal import Decimal

ERROR_QUEUE_LENGTH = 20


class ScpiError(Exception):
    """An error the instrument queues: SCPI code and message."""

    def __init__(self, code: int, message: str) -> None:
        super().__init__(f"{code},{message}")
        self.code = code
        self.message = message


UNDEFINED_HEADER = ScpiError(-113, "Undefined header")
MISSING_PARAMETER = ScpiError(-109, "Missing parameter")
PARAMETER_NOT_ALLOWED = ScpiError(-108, "Parameter not allowed")
ILLEGAL_PARAMETER = ScpiError(-224, "Illegal parameter value")
DATA_TYPE_ERROR = ScpiError(-104, "Data type error")
SUFFIX_ERROR = ScpiError(-131, "Invalid suffix")
DATA_OUT_OF_RANGE = ScpiError(-222, "Data out of range")
INPUT_BUFFER_OVERRUN = ScpiError(-363, "Input buffer overrun")


class ErrorQueue:
    """SCPI's error queue: first in, first out; on overflow the last entry becomes -350."""

    def __init__(self, length: int = ERROR_QUEUE_LENGTH) -> None:
        self._length = length
        self._entries: deque[tuple[int, str]] = deque()

    def push(self, code: int, message: str) -> None:
        if len(self._entries) < self._length:
            self._entries.append((code, message))
        else:
            self._entries[-1] = (-350, "Queue overflow")

    def pop(self) -> tuple[int, str]:
        return self._entries.popleft() if self._entries else (0, "No error")

    def clear(self) -> None:
        self._entries.clear()

    def __len__(self) -> int:
        return len(self._entries)


def format_error(code: int, message: str) -> str:
    return f'{code:+d},"{message}"'


def format_number(value: float) -> str:
    """The 33220A's response format, e.g. +1.000000000000000E+03 (from the shortest decimal
    that round-trips, so 9.9e37 prints as +9.900000000000000E+37)."""
    if value == 0:
        return "+0.000000000000000E+00"
    mantissa, exponent = format(Decimal(repr(float(value))), "+.15E").split("E")
    return f"{mantissa}E{int(exponent):+03d}"


# --- headers --------------------------------------------------------------------------------


@dataclass(frozen=True)
class Node:
    long: str  # as written in the pattern, e.g. "FREQuency"
    optional: bool

    @property
    def short(self) -> str:
        return "".join(c for c in self.long if c.isupper() or c.isdigit())

    def matches(self, token: str) -> bool:
        t = token.upper()
        return t in (self.short.upper(), self.long.upper())


def parse_pattern(pattern: str) -> list[Node]:
    """'[SOURce:]VOLTage[:OFFSet]' → nodes, brackets marking the optional ones."""
    nodes = []
    for optional, required in re.findall(r"\[:?([A-Za-z0-9]+):?\]|([A-Za-z0-9]+)", pattern):
        name = optional or required
        nodes.append(Node(name, optional=bool(optional)))
    return nodes


def _expansions(nodes: list[Node]) -> list[list[Node]]:
    """Every way of leaving out optional nodes, longest first."""
    optional = [i for i, n in enumerate(nodes) if n.optional]
    out = []
    for keep in itertools.product((True, False), repeat=len(optional)):
        kept = dict(zip(optional, keep, strict=True))
        out.append([n for i, n in enumerate(nodes) if kept.get(i, True)])
    return out


Handler = Callable[[list[str]], str | None]


@dataclass(frozen=True)
class Command:
    nodes: list[Node]
    set: Handler | None
    query: Handler | None


class CommandTree:
    """Commands by header pattern; each may be a setting, a query or both."""

    def __init__(self) -> None:
        self._commands: list[Command] = []
        self._common: dict[str, tuple[Handler | None, Handler | None]] = {}

    def add(self, pattern: str, set: Handler | None = None, query: Handler | None = None) -> None:
        """Register a command: `pattern` like 'BURSt:NCYCles' or a common one like '*IDN'."""
        if pattern.startswith("*"):
            self._common[pattern.upper()] = (set, query)
        else:
            self._commands.append(Command(parse_pattern(pattern), set, query))

    def find(self, tokens: Sequence[str]) -> tuple[Command, list[Node]]:
        """The command these header tokens name, and its nodes as they matched."""
        for command in self._commands:
            for nodes in _expansions(command.nodes):
                if len(nodes) == len(tokens) and all(
                    n.matches(t) for n, t in zip(nodes, tokens, strict=True)
                ):
                    return command, nodes
        raise UNDEFINED_HEADER

    def common(self, header: str) -> tuple[Handler | None, Handler | None]:
        try:
            return self._common[header.upper()]
        except KeyError:
            raise UNDEFINED_HEADER from None


def _split_top_level(text: str, separator: str) -> list[str]:
    """Split on `separator` outside double-quoted strings."""
    parts: list[str] = []
    current: list[str] = []
    quoted = False
    for ch in text:
        if ch == '"':
            quoted = not quoted
        if ch == separator and not quoted:
            parts.append("".join(current))
            current = []
        else:
            current.append(ch)
    parts.append("".join(current))
    return parts


class Interpreter:
    """Runs program messages against a command tree, queuing errors."""

    def __init__(self, tree: CommandTree, errors: ErrorQueue) -> None:
        self.tree = tree
        self.errors = errors

    def execute(self, message: str) -> str | None:
        """Run one program message; the response line (without terminator) if it queried."""
        answers: list[str] = []
        path: list[Node] = []
        for unit in _split_top_level(message.strip(), ";"):
            unit = unit.strip()
            if not unit:
                continue
            try:
                answer, path = self._execute_unit(unit, path)
            except ScpiError as error:
                self.errors.push(error.code, error.message)
                continue
            except (ArithmeticError, ValueError):  # a value the instrument cannot represent
                self.errors.push(DATA_OUT_OF_RANGE.code, DATA_OUT_OF_RANGE.message)
                continue
            if answer is not None:
                answers.append(answer)
        return ";".join(answers) if answers else None

    def _execute_unit(self, unit: str, path: list[Node]) -> tuple[str | None, list[Node]]:
        header, _, rest = unit.partition(" ")
        params = [p.strip() for p in _split_top_level(rest, ",")] if rest.strip() else []
        is_query = header.endswith("?")
        header = header.rstrip("?")
        if header.startswith("*"):
            set_handler, query_handler = self.tree.common(header)
            handler = query_handler if is_query else set_handler
            if handler is None:
                raise UNDEFINED_HEADER
            return handler(params), path
        absolute = header.startswith(":")
        tokens = [t for t in header.split(":") if t]
        if not tokens:
            raise UNDEFINED_HEADER
        prefix = [] if absolute else [n.long for n in path]
        command, nodes = self.tree.find(prefix + tokens)
        handler = command.query if is_query else command.set
        if handler is None:
            raise UNDEFINED_HEADER
        return handler(params), nodes[:-1]


# --- parameters -------------------------------------------------------------------------------

_NUMBER = re.compile(r"^([+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?)\s*([A-Za-z]*)$")


def parse_number(
    text: str,
    suffixes: dict[str, float],
    keywords: dict[str, float] | None = None,
) -> float:
    """A numeric parameter: a number with an optional unit suffix (multiplier to SI), or a
    keyword such as MIN, MAX, DEF."""
    keywords = keywords or {}
    word = text.strip().upper()
    for name, value in keywords.items():
        if word in (name[:3], name):
            return value
    match = _NUMBER.match(text.strip())
    if match is None:
        raise DATA_TYPE_ERROR
    number, suffix = float(match.group(1)), match.group(2).upper()
    if suffix and suffix not in suffixes:
        raise SUFFIX_ERROR
    value = number * suffixes[suffix] if suffix else number
    if not math.isfinite(value):  # 1e999: no instrument holds it
        raise DATA_OUT_OF_RANGE
    return value


def parse_bool(text: str) -> bool:
    word = text.strip().upper()
    if word in ("ON", "1"):
        return True
    if word in ("OFF", "0"):
        return False
    raise ILLEGAL_PARAMETER


def parse_choice(text: str, choices: Sequence[str]) -> str:
    """One of `choices`, given in long form (e.g. TRIGgered), matched by short or long form."""
    for choice in choices:
        if Node(choice, optional=False).matches(text.strip()):
            return Node(choice, optional=False).short.upper()
    raise ILLEGAL_PARAMETER


def one(params: list[str]) -> str:
    if not params:
        raise MISSING_PARAMETER
    if len(params) > 1:
        raise PARAMETER_NOT_ALLOWED
    return params[0]


def none(params: list[str]) -> None:
    if params:
        raise PARAMETER_NOT_ALLOWED
