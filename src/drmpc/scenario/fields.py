"""Reading scenario documents: the field readers, their messages, and the table machinery of the sections.

Every value of a document is read by a small reader (``read_number``, ``read_integer``, ``read_choice``,
``read_vector``, ...) that returns the checked value or raises :class:`ScenarioError` naming the field path and
saying what was expected, what was found and how to fix it (with a "did you mean" suggestion for a misspelt
word). A section (``plant``, ``controller.solver``, ...) is a :class:`Section`: the spec class it builds and a
tuple of :class:`Field` rows, each a key and its reader, read by the one generic :func:`read_section`. The
tables themselves are in :mod:`drmpc.scenario.sections`.
"""

from __future__ import annotations

import difflib
import math
import re
import reprlib
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any, NoReturn

import numpy as np

from ..core import Polytope, box, from_vertices
from ..errors import GeometryError, ScenarioError

_ID_PATTERN = re.compile(r"[A-Za-z0-9_.-]+")
_ID_TEXT = "a string of letters, digits, '_', '.' and '-'"

_repr = reprlib.Repr()
_repr.maxstring = 60
_repr.maxother = 60
_repr.maxlong = 40
_repr.maxlevel = 2
_repr.maxlist = _repr.maxtuple = 6
_repr.maxdict = 5

# ---------------------------------------------------------------------------------------------------------
# messages and the readers of single values


def fail(path: str, message: str) -> NoReturn:
    """Raise the :class:`ScenarioError` of the field at ``path``."""
    raise ScenarioError(path, message)


def join(path: str, key: str) -> str:
    return f"{path}.{key}" if path else key


def show(value: object) -> str:
    """A short repr of a user value (never raises, truncates long or deep values)."""
    try:
        return _repr.repr(value)
    except Exception:  # a huge int (str conversion limit) or an object with a broken __repr__
        return f"<{type(value).__name__}>"


def _kind(value: object) -> str:
    if value is None:
        return "null"
    if isinstance(value, (bool, np.bool_)):
        return "a boolean"
    if isinstance(value, (int, np.integer)):
        return "an integer"
    if isinstance(value, (float, np.floating)):
        return "a float"
    if isinstance(value, str):
        return "a string"
    if isinstance(value, (bytes, bytearray)):
        return "bytes"
    if isinstance(value, Mapping):
        return "a mapping"
    if isinstance(value, (list, tuple)):
        return "a list"
    return f"a {type(value).__name__}"


def found(value: object) -> str:
    """``found ...`` text: the value and its YAML-level kind."""
    if value is None:
        return "null (nothing)"
    if isinstance(value, (bool, np.bool_)):
        return f"{'true' if value else 'false'} (a boolean)"
    if isinstance(value, (list, tuple)):
        n = len(value)
        return f"{show(list(value))} (a list of {n} item{'' if n == 1 else 's'})"
    return f"{show(value)} ({_kind(value)})"


def suggest(word: object, choices: tuple[str, ...] | list[str]) -> str:
    """``did you mean 'x'? `` for the choice closest to ``word`` (or an empty string)."""
    if not isinstance(word, str):
        return ""
    close = difflib.get_close_matches(word, list(choices), n=1, cutoff=0.6)
    if not close:
        close = [c for c in choices if c.lower() == word.lower()]
    return f"did you mean {close[0]!r}? " if close else ""


def read_mapping(
    value: object, path: str, allowed: tuple[str, ...], *, required: tuple[str, ...] = (), what: str = ""
) -> dict[str, Any]:
    """Check a mapping: string keys, no unknown keys (with a suggestion), the required keys present."""
    where = path or "the top level"
    if not isinstance(value, Mapping):
        fail(path, f"expected {what or 'a mapping'}, found {found(value)}")
    out: dict[str, Any] = {}
    for key, item in value.items():
        if not isinstance(key, str):
            fail(
                path,
                f"keys must be strings, found the key {found(key)}; allowed keys at {where}: " + ", ".join(allowed),
            )
        if key not in allowed:
            fail(
                join(path, key),
                f"unknown key {key!r}; {suggest(key, allowed)}allowed keys at {where}: {', '.join(allowed)}",
            )
        out[key] = item
    for key in required:
        if key not in out:
            fail(join(path, key), f"required key {key!r} is missing; add it to {where}")
    return out


def read_number(value: object, path: str, *, gt: float | None = None, ge: float | None = None, hint: str = "") -> float:
    """A finite real number (bools refused), optionally bounded below."""
    bound = f" > {gt:g}" if gt is not None else f" >= {ge:g}" if ge is not None else ""
    expected = f"a finite number{bound}"
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.integer, np.floating)):
        fix = "write a number (without quotes)"
        if isinstance(value, str):
            try:
                float(value)
                fix = "remove the quotes around the number"
            except ValueError:
                pass
        fail(path, f"expected {expected}, found {found(value)}; {fix}")
    try:
        x = float(value)
    except OverflowError:
        fail(path, f"expected {expected}, found an integer too large for a float; use a smaller value")
    if not math.isfinite(x):
        fail(path, f"expected {expected}, found {x!r} (not finite); replace it with a finite value")
    if (gt is not None and not x > gt) or (ge is not None and not x >= ge):
        fail(path, f"expected {expected}, found {x!r}; " + (hint or f"use a value{bound}"))
    return x


def read_integer(value: object, path: str, *, ge: int) -> int:
    """A whole number (bools and floats refused), at least ``ge``."""
    expected = f"an integer >= {ge}"
    if isinstance(value, (float, np.floating)):
        fail(path, f"expected {expected}, found {found(value)}; write a whole number without a decimal point")
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
        fail(path, f"expected {expected}, found {found(value)}; write a whole number (without quotes)")
    n = int(value)
    if n < ge:
        fail(path, f"expected {expected}, found {found(n)}; use a value >= {ge}")
    return n


def read_boolean(value: object, path: str) -> bool:
    if not isinstance(value, (bool, np.bool_)):
        fail(path, f"expected true or false, found {found(value)}")
    return bool(value)


def read_string(value: object, path: str, *, allow_empty: bool = False) -> str:
    expected = "a string" if allow_empty else "a non-empty string"
    if not isinstance(value, str):
        fail(path, f"expected {expected}, found {found(value)}; quote it if YAML reads it as something else")
    if not allow_empty and not value.strip():
        fail(path, f"expected {expected}, found {found(value)}; write some text")
    return str(value)  # a plain str, also for str subclasses such as numpy.str_


def read_identifier(value: object, path: str) -> str:
    if not isinstance(value, str):
        fail(path, f"expected an id ({_ID_TEXT}), found {found(value)}; quote it, e.g. id: 'a1'")
    if not _ID_PATTERN.fullmatch(value):
        fail(
            path,
            f"expected an id ({_ID_TEXT}), found {found(value)}; ids become network keys, so use only "
            "those characters (e.g. 'a1', 'robot_2')",
        )
    return str(value)


def read_choice(value: object, path: str, choices: tuple[str, ...], what: str) -> str:
    if isinstance(value, str) and value in choices:
        return str(value)
    options = ", ".join(repr(c) for c in choices)
    fail(path, f"unknown {what} {found(value)}; {suggest(value, choices)}choose one of {options}")


def read_list(value: object, path: str, what: str) -> list[Any]:
    if isinstance(value, np.ndarray):
        value = value.tolist()
    if not isinstance(value, (list, tuple)):
        fail(path, f"expected {what}, found {found(value)}")
    return list(value)


def read_vector(value: object, path: str, n: int, what: str, *, gt: float | None = None) -> tuple[float, ...]:
    items = read_list(value, path, what)
    if len(items) != n:
        fail(path, f"expected {what}, found {found(items)}")
    return tuple(read_number(v, f"{path}[{k}]", gt=gt) for k, v in enumerate(items))


def read_auto_or_number(value: object, path: str, *, gt: float) -> float | None:
    if value == "auto" and isinstance(value, str):
        return None
    hint = "; " + suggest(value, ("auto",)).strip() if suggest(value, ("auto",)) else ""
    if (
        isinstance(value, str)
        or not isinstance(value, (int, float, np.integer, np.floating))
        or isinstance(value, (bool, np.bool_))
    ):
        fail(path, f"expected a finite number > {gt:g} or 'auto', found {found(value)}{hint}")
    return read_number(value, path, gt=gt)


def _geometry_message(exc: GeometryError, what: str) -> str:
    text = str(exc)
    return text[len(what) + 2 :] if text.startswith(f"{what}: ") else text


def read_polygon(value: object, path: str) -> Polytope:
    items = read_list(value, path, "a list of [x, y] vertices (at least 3)")
    if len(items) < 3:
        fail(
            path,
            f"a polygon needs at least 3 vertices, found {found(items)}; list its corners [[x, y], ...]",
        )
    points = [read_vector(p, f"{path}[{k}]", 2, "an [x, y] pair of numbers") for k, p in enumerate(items)]
    try:
        with np.errstate(all="ignore"):
            return from_vertices(points, what="polygon")
    except GeometryError as exc:
        fail(path, _geometry_message(exc, "polygon"))


def vertex_tuple(poly: Polytope) -> tuple[tuple[float, float], ...]:
    return tuple((float(x), float(y)) for x, y in poly.vertices)


def read_footprint(value: object, path: str) -> tuple[tuple[float, float], ...]:
    what = "{box: {length, width, center}} or {polygon: [[x, y], ...]}"
    d = read_mapping(value, path, ("box", "polygon"), what=what)
    if len(d) != 1:
        fail(path, f"expected exactly one of 'box' or 'polygon', found {found(value)}; use {what}")
    if "polygon" in d:
        return vertex_tuple(read_polygon(d["polygon"], join(path, "polygon")))
    bpath = join(path, "box")
    b = read_mapping(
        d["box"],
        bpath,
        ("length", "width", "center"),
        required=("length", "width"),
        what="a mapping {length, width, center}",
    )
    length = read_number(b["length"], join(bpath, "length"), gt=0.0)
    width = read_number(b["width"], join(bpath, "width"), gt=0.0)
    cx, cy = read_vector(b.get("center", [0.0, 0.0]), join(bpath, "center"), 2, "an [x, y] pair of numbers")
    try:
        with np.errstate(all="ignore"):
            poly = box(length, width, (cx, cy))
    except GeometryError as exc:
        fail(bpath, _geometry_message(exc, "box"))
    return vertex_tuple(poly)


# ---------------------------------------------------------------------------------------------------------
# sections: a table of Field rows per spec class, read by one generic function

#: ``reader(value, path, context) -> checked value``; ``context`` holds the top-level values read so far
Reader = Callable[[object, str, Mapping[str, Any]], Any]


@dataclass(frozen=True)
class Field:
    """One key of a section and its reader (build the common rows with the class methods).

    ``words`` are literal strings that stand for a value instead of being read (``period: lockstep`` ->
    ``None``).
    """

    key: str
    read: Reader
    words: tuple[tuple[str, Any], ...] = ()

    @classmethod
    def number(
        cls,
        key: str,
        *,
        gt: float | None = None,
        ge: float | None = None,
        hint: str = "",
        most: float | None = None,
        above: str = "",
        words: tuple[tuple[str, Any], ...] = (),
    ) -> Field:
        """A finite number (:func:`read_number`); above ``most`` the error is ``above.format(value)``."""

        def read(value: object, path: str, context: Mapping[str, Any]) -> float:
            x = read_number(value, path, gt=gt, ge=ge, hint=hint)
            if most is not None and x > most:
                fail(path, above.format(x))
            return x

        return cls(key, read, words)

    @classmethod
    def integer(cls, key: str, *, ge: int, words: tuple[tuple[str, Any], ...] = ()) -> Field:
        return cls(key, lambda value, path, context: read_integer(value, path, ge=ge), words)

    @classmethod
    def boolean(cls, key: str) -> Field:
        return cls(key, lambda value, path, context: read_boolean(value, path))

    @classmethod
    def string(cls, key: str, *, allow_empty: bool = False) -> Field:
        return cls(key, lambda value, path, context: read_string(value, path, allow_empty=allow_empty))

    @classmethod
    def choice(cls, key: str, choices: tuple[str, ...], what: str) -> Field:
        return cls(key, lambda value, path, context: read_choice(value, path, choices, what))

    @classmethod
    def auto_or_number(cls, key: str, *, gt: float) -> Field:
        return cls(key, lambda value, path, context: read_auto_or_number(value, path, gt=gt))

    @classmethod
    def vector(cls, key: str, n: int, what: str, *, gt: float | None = None) -> Field:
        return cls(key, lambda value, path, context: read_vector(value, path, n, what, gt=gt))

    @classmethod
    def section(cls, key: str, section: Section) -> Field:
        """A nested section (it sees the same context)."""
        return cls(key, lambda value, path, context: read_section(section, value, path, context))

    @classmethod
    def value(cls, key: str, reader: Callable[[object, str], Any]) -> Field:
        """A row read by ``reader(value, path)``, which needs no context."""
        return cls(key, lambda value, path, context: reader(value, path))


@dataclass(frozen=True)
class Section:
    """A mapping of a document, read into the frozen dataclass ``spec`` from its table of ``fields``.

    The fields are read in their order (the order of the checks), or in the document's order with
    ``document_order``. ``keys`` lists the allowed keys in the order messages name them (default: the fields'
    keys); ``what`` is the expected text (default ``a mapping {k1, k2, ...}``); ``word`` is a string that stands
    for all the defaults (``terminal: auto``); ``check`` checks the built value across its fields.
    """

    spec: Callable[..., Any]
    fields: tuple[Field, ...]
    keys: tuple[str, ...] = ()
    what: str = ""
    required: tuple[str, ...] = ()
    word: str | None = None
    document_order: bool = False
    check: Callable[[Any, str], None] | None = None

    @property
    def allowed(self) -> tuple[str, ...]:
        return self.keys or tuple(f.key for f in self.fields)

    @property
    def expected(self) -> str:
        return self.what or "a mapping {" + ", ".join(self.allowed) + "}"


def read_fields(
    fields: tuple[Field, ...], d: Mapping[str, Any], path: str, context: Mapping[str, Any] | None = None
) -> dict[str, Any]:
    """The values of the ``fields`` present in the checked mapping ``d``, by key (absent keys keep defaults).

    ``context`` is passed to every reader; ``None`` makes it the values read so far (for the top level).
    """
    kw: dict[str, Any] = {}
    scope = kw if context is None else context
    for f in fields:
        if f.key not in d:
            continue
        value = d[f.key]
        word = next((w for w in f.words if isinstance(value, str) and value == w[0]), None)
        kw[f.key] = f.read(value, join(path, f.key), scope) if word is None else word[1]
    return kw


def read_section(section: Section, value: object, path: str, context: Mapping[str, Any] | None = None) -> Any:
    """Check ``value`` against the section's keys, read its fields and build the section's spec."""
    if section.word is not None and isinstance(value, str):
        if value == section.word:
            return section.spec()
        fail(path, f"expected {section.expected}, found {found(value)}")
    d = read_mapping(value, path, section.allowed, required=section.required, what=section.expected)
    fields = section.fields
    if section.document_order:
        rows = {f.key: f for f in fields}
        fields = tuple(rows[k] for k in d)
    made = section.spec(**read_fields(fields, d, path, context))
    if section.check is not None:
        section.check(made, path)
    return made
