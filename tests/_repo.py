"""The source checkout the tests run from (the package itself never looks for it: it reads its
bundled data with importlib.resources)."""

from pathlib import Path


def repo_root() -> Path:
    """The checkout's top folder (holding scenarios/, models/, examples/)."""
    return Path(__file__).resolve().parents[1]


def shared_folder() -> Path:
    """The workplace's shared/ folder: $IRSFUSION_SHARED, else the nearest shared/ above the
    checkout (as the run files' ${IRSFUSION_SHARED} resolves it, recorded/runfile.py)."""
    import os

    if os.environ.get("IRSFUSION_SHARED"):
        return Path(os.environ["IRSFUSION_SHARED"])
    for d in repo_root().parents:
        if (d / "shared").is_dir():
            return d / "shared"
    return repo_root().parent / "shared"
