"""Reading TOML files (experiments, scenes, settings, campaigns, ensembles) with one-line errors."""

from __future__ import annotations

import os
import tomllib
from pathlib import Path

from aeproc.core.errors import AeprocError


def read_toml(path: str | os.PathLike[str], *, what: str) -> dict:
    """The tables of a TOML file, with one-line errors that name it and what it should be.

    Raises ``FileNotFoundError`` ("<path>: no such <what> file") or
    :class:`~aeproc.core.errors.AeprocError` ("<path>: not a valid TOML <what> file (…)").
    """
    p = Path(path)
    if not p.is_file():
        raise FileNotFoundError(f"{p}: no such {what} file")
    try:
        return tomllib.loads(p.read_text(encoding="utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise AeprocError(f"{p}: not a valid TOML {what} file ({exc})") from None
