"""The source checkout the tests run from (the package itself never looks for it: it reads its
bundled data with importlib.resources)."""

from pathlib import Path


def repo_root() -> Path:
    """The checkout's top folder (holding scenarios/, models/, examples/)."""
    return Path(__file__).resolve().parents[1]
