"""Reading YAML as the package's configuration files are read.

PyYAML follows YAML 1.1, which reads ``3e-4`` (no dot) as a string; YAML 1.2, and the
people who write configs, read it as the number. :func:`load_yaml` takes it as a float,
and answers a file that is missing, a folder, not UTF-8 or not YAML with ``ValueError``
naming the file, instead of a parser's traceback.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import IO, Any

import yaml

from . import checks

__all__ = ["EXPONENT_FLOAT", "dump_yaml", "load_yaml", "parse_yaml"]

#: YAML 1.2's floats with an exponent that YAML 1.1 reads as strings (``1e-4``, ``-2E+3``,
#: ``.5e3``, ``1.e5``: no dot, or no sign in the exponent)
EXPONENT_FLOAT = re.compile(r"^[-+]?(?:[0-9]+(?:\.[0-9]*)?|\.[0-9]+)[eE][-+]?[0-9]+$")


class _Loader(yaml.SafeLoader):
    """The safe loader, reading :data:`EXPONENT_FLOAT` as floats."""


class _Dumper(yaml.SafeDumper):
    """The safe dumper, quoting a string that :class:`_Loader` would read as a float."""


for _cls in (_Loader, _Dumper):
    _cls.add_implicit_resolver("tag:yaml.org,2002:float", EXPONENT_FLOAT,
                               list("-+.0123456789"))


def parse_yaml(text: str, what: str = "YAML text") -> Any:
    """``text`` read as YAML (:class:`_Loader`); ``ValueError`` naming ``what`` and the
    parser's first line (with its line and column) for text that is not YAML."""
    try:
        return yaml.load(text, Loader=_Loader)  # noqa: S506  (a SafeLoader subclass)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = "" if mark is None else f" at line {mark.line + 1}, column {mark.column + 1}"
        problem = getattr(exc, "problem", None) or " ".join(str(exc).split())
        raise ValueError(f"{what} is not valid YAML: {problem}{where}") from None


def dump_yaml(data: Any, stream: IO[str]) -> None:
    """Write ``data`` as :func:`parse_yaml` reads it back (keys in their order)."""
    yaml.dump(data, stream, Dumper=_Dumper, sort_keys=False)


def load_yaml(what: str, path: str | Path) -> Any:
    """The YAML file ``path`` read (:func:`parse_yaml`); ``what`` names it in errors
    (``"config file"``): missing, a folder, not UTF-8 text or not YAML."""
    p = checks.existing_file(what, path)
    try:
        text = p.read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        raise ValueError(f"{what} {str(p)!r} is not UTF-8 text ({exc.reason} at byte "
                         f"{exc.start})") from None
    return parse_yaml(text, f"{what} {str(p)!r}")
