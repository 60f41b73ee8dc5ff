"""Loading scenarios: a built-in name, a YAML file or a dict -> a validated, frozen :class:`Scenario`.

Sources are read into a plain document (YAML through a strict loader: no duplicate keys, ``1e-6`` is a float),
the document is read by the section tables (:mod:`drmpc.scenario.sections`) and the placement is checked
(:mod:`drmpc.scenario.placement`); everything is checked before any solve and every problem raises
:class:`ScenarioError` naming the field path (``agents[2].goal``).
"""

from __future__ import annotations

import os
import re
from collections.abc import Mapping
from importlib import resources
from importlib.resources.abc import Traversable
from pathlib import Path
from typing import Any

import yaml

from ..errors import ScenarioError
from .fields import fail, found, show, suggest
from .placement import check_placement
from .sections import read_document
from .spec import Scenario

_PACKAGE = __name__.rpartition(".")[0] or "drmpc.scenario"


class _StrictLoader(yaml.SafeLoader):
    """SafeLoader that rejects duplicate keys and reads ``1e-6`` as a float (YAML 1.2), not a string."""

    def construct_mapping(self, node: yaml.Node, deep: bool = False) -> dict[Any, Any]:
        if isinstance(node, yaml.MappingNode):
            seen: set[Any] = set()
            for key_node, _ in node.value:
                if key_node.tag == "tag:yaml.org,2002:merge" or not isinstance(key_node, yaml.ScalarNode):
                    continue  # merge keys may override; non-scalar keys are refused by the base class
                key = self.construct_object(key_node, deep=deep)
                if key in seen:
                    raise yaml.constructor.ConstructorError(
                        "while constructing a mapping",
                        node.start_mark,
                        f"found the key {key!r} twice; remove one of them",
                        key_node.start_mark,
                    )
                seen.add(key)
        return super().construct_mapping(node, deep=deep)


_StrictLoader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?(?:[0-9][0-9_]*(?:\.[0-9_]*)?|\.[0-9_]+)[eE][-+]?[0-9]+$"),
    list("-+0123456789."),
)


def _build(doc: object) -> Scenario:
    """Validate a plain document (already parsed YAML or a user dict) into a Scenario."""
    scenario = read_document(doc)
    check_placement(scenario.agents, scenario.obstacles, scenario.workspace)
    return scenario


def _parse_yaml(text: str, origin: str) -> object:
    try:
        return yaml.load(text, Loader=_StrictLoader)  # noqa: S506 - a SafeLoader subclass
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark is not None else ""
        detail = "; ".join(x for x in (exc.context, exc.problem) if x) or "syntax error"
        fail("", f"{origin}: invalid YAML{where}: {detail}; fix the syntax there")
    except Exception as exc:  # the YAML library's own failures (bad !!int, deep nesting ...)
        fail("", f"{origin}: invalid YAML: {type(exc).__name__}: {show(str(exc))}")


def _load_text(text: str, origin: str) -> Scenario:
    doc = _parse_yaml(text, origin)
    if doc is None:
        fail("", f"{origin}: the document is empty; a scenario needs at least 'name' and 'agents'")
    try:
        return _build(doc)
    except ScenarioError as exc:
        raise ScenarioError(exc.path, f"{exc.message} [in {origin}]") from None


def _load_file(path: Path) -> Scenario:
    known = ", ".join(sorted(_builtin_files())) or "none"
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        fail("", f"scenario file not found: {str(path)!r}; check the path, or use a built-in name ({known})")
    except IsADirectoryError:
        fail("", f"{str(path)!r} is a directory; expected a YAML scenario file")
    except UnicodeDecodeError as exc:
        fail("", f"{str(path)!r} is not UTF-8 text ({exc.reason} at byte {exc.start}); save it as UTF-8 YAML")
    except (OSError, ValueError) as exc:
        fail("", f"cannot read the scenario file {str(path)!r}: {exc}")
    return _load_text(text, str(path))


def _builtin_files() -> dict[str, Traversable]:
    """Built-in scenario files by name (file stem), sorted."""
    try:
        folder = resources.files(_PACKAGE).joinpath("builtin")
        entries = [e for e in folder.iterdir() if e.name.endswith(".yaml") and e.is_file()]
    except (OSError, ImportError, TypeError, ValueError):
        return {}
    return {e.name[: -len(".yaml")]: e for e in sorted(entries, key=lambda e: e.name)}


def _load_builtin(name: str, entry: Traversable) -> Scenario:
    origin = f"built-in scenario {name!r}"
    try:
        text = entry.read_text(encoding="utf-8")
    except (OSError, ValueError) as exc:
        fail("", f"cannot read the {origin}: {exc}")
    return _load_text(text, origin)


def _load_string(text: str) -> Scenario:
    files = _builtin_files()
    if text in files:
        return _load_builtin(text, files[text])
    looks_like_path = any(sep in text for sep in ("/", "\\", os.sep)) or text.endswith((".yaml", ".yml"))
    if not looks_like_path:
        try:
            is_file = Path(text).is_file()
        except (OSError, ValueError):
            is_file = False
        if not is_file:
            names = tuple(files)
            fail(
                "",
                f"unknown built-in scenario {text!r}; {suggest(text, names)}the built-in scenarios are "
                f"{', '.join(names) or 'none'}; or give a path to a YAML file (ending in .yaml)",
            )
    return _load_file(Path(text))


def load_scenario(source: object) -> Scenario:
    """Load and validate a scenario.

    ``source`` is a built-in scenario name (see :func:`builtin_scenarios`), a path (``str`` or
    :class:`pathlib.Path`) to a YAML file, or a mapping in the scenario-file schema. A string that names a
    built-in scenario is loaded as that scenario even if a file of the same name exists; any other string
    is a path. Every problem raises :class:`ScenarioError` naming the offending field; nothing else escapes.
    """
    expected = "a built-in scenario name, a path to a YAML file (str or pathlib.Path) or a dict"
    if isinstance(source, Mapping):
        return _build(source)
    if isinstance(source, str):
        return _load_string(source)
    if isinstance(source, os.PathLike):
        try:
            fs_path = os.fspath(source)
        except (TypeError, ValueError) as exc:
            fail("", f"expected {expected}, found a path-like object that fails: {exc}")
        if isinstance(fs_path, str):
            return _load_file(Path(fs_path))
        source = fs_path
    if isinstance(source, (bytes, bytearray)):
        fail(
            "",
            f"expected {expected}, found bytes; decode them to a str path, or parse the YAML and pass the dict",
        )
    fail("", f"expected {expected}, found {found(source)}")


def builtin_scenarios() -> dict[str, str]:
    """Built-in scenario names mapped to their one-line descriptions (the first line of ``description``)."""
    out: dict[str, str] = {}
    for name, entry in _builtin_files().items():
        description = ""
        try:
            doc = yaml.load(entry.read_text(encoding="utf-8"), Loader=_StrictLoader)  # noqa: S506
        except Exception:  # a broken built-in file is reported by load_scenario, not here
            doc = None
        if isinstance(doc, Mapping) and isinstance(doc.get("description"), str):
            lines = doc["description"].strip().splitlines()
            description = lines[0].strip() if lines else ""
        out[name] = description
    return out
