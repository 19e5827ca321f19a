"""The problem files shipped with codesign_nlp, found from any working directory.

``codesign demo`` (and the examples) name shipped problems by file name. They
are looked up, in order, in

1. ``problems/`` beside the package (a source checkout or an editable
   install: ``<repository>/problems``);
2. ``<sys.prefix>/share/codesign_nlp/problems`` (a wheel install: the
   ``data-files`` entry of ``pyproject.toml``).
"""

from __future__ import annotations

import sys
from pathlib import Path

from codesign_nlp.exceptions import ProblemFileError

__all__ = ["DEMO_PROBLEM", "resolve_problem_path", "shipped_problem_dirs"]

DEMO_PROBLEM = "planar_2r_three_tasks.toml"
"""The problem file ``codesign demo`` shows when given none."""


def shipped_problem_dirs() -> list[Path]:
    """The folders that may hold the shipped problem files, in lookup order (existing ones only)."""
    candidates = [
        Path(__file__).resolve().parents[2] / "problems",
        Path(sys.prefix) / "share" / "codesign_nlp" / "problems",
    ]
    return [folder for folder in candidates if folder.is_dir()]


def resolve_problem_path(path: str | Path) -> Path:
    """A problem file path as given if it exists, else the shipped file of that name.

    Raises:
        ProblemFileError: neither exists (the message lists where it looked).
    """
    path = Path(path)
    if path.exists():
        return path
    folders = shipped_problem_dirs()
    for folder in folders:
        candidate = folder / path.name
        if candidate.exists():
            return candidate
    looked = ", ".join(str(f) for f in folders) or "no shipped problems folder found"
    raise ProblemFileError(f"problem file '{path}' not found (also looked for '{path.name}' in: {looked})")
