"""Print the requirements that pin each dependency in pyproject.toml to its declared floor, for pip -r.

    python .ci/lowest_versions.py [EXTRA ...]

The package's own dependencies and those of each EXTRA named: ``name>=X`` becomes ``name==X`` (a requirement with
no floor is an error, since CI could not say what it tests). torch is left out: its floor from PyPI is a multi-GB
CUDA build, so CI installs the CPU pin of the Makefile beside these.
"""

from __future__ import annotations

import re
import sys
import tomllib
from pathlib import Path

PYPROJECT = Path(__file__).resolve().parents[1] / "pyproject.toml"
LEFT_OUT = {"torch"}


def lowest(requirement: str) -> str | None:
    """``name==floor`` for ``name>=floor[,...]`` (markers and extras kept); None for a package left out."""
    found = re.fullmatch(r"\s*([A-Za-z0-9_.-]+)(\[[^]]*\])?\s*([^;]*?)\s*(;.*)?", requirement)
    if found is None:
        raise SystemExit(f"lowest_versions.py: cannot read the requirement {requirement!r}")
    name, extras, specifiers, marker = found.groups()
    if name.lower() in LEFT_OUT:
        return None
    floor = re.search(r">=\s*([^,\s]+)", specifiers)
    if floor is None:
        raise SystemExit(f"lowest_versions.py: {requirement!r} declares no floor (>=); add one to pyproject.toml")
    return f"{name}{extras or ''}=={floor.group(1)}{' ' + marker if marker else ''}"


def main(extras: list[str]) -> int:
    project = tomllib.loads(PYPROJECT.read_text())["project"]
    optional = project.get("optional-dependencies", {})
    unknown = [extra for extra in extras if extra not in optional]
    if unknown:
        have = ", ".join(optional)
        raise SystemExit(f"lowest_versions.py: no extra {', '.join(unknown)} in pyproject.toml; it has {have}")
    requirements = [*project["dependencies"], *(r for extra in extras for r in optional[extra])]
    print("\n".join(pin for pin in map(lowest, requirements) if pin is not None))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
