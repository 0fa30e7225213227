"""Where a result came from: the package versions and the source tree's git commit.

One collector for every file that records its provenance: ``manifest.json`` (outdir, sweep),
the MCAP's ``diffbot.versions`` metadata (mcaplog) and the report's version table.

* Versions come from the installed distributions' metadata (``importlib.metadata``), never from
  a module attribute that a stale build could leave behind.
* The git commit is recorded only when the package's own source tree is a git checkout (the
  editable install of a clone). An installed wheel lives in ``site-packages``; if that folder
  sits inside some other git repository (a user's project with its virtual environment inside),
  ``git -C site-packages`` would answer with *that* repository's commit. So the commit is taken
  only when the package folder's parent is the top of a work tree that tracks this package.

A leaf module: it imports nothing of the project (mcaplog, which never imports the simulator,
uses it as well as outdir).
"""

from __future__ import annotations

import platform
import subprocess
from importlib import metadata
from pathlib import Path


__all__ = ["DISTRIBUTIONS", "NO_COMMIT", "versions", "git_commit", "collect", "source_root"]


#: the distributions a result depends on (manifests, MCAP metadata and the report name these)
DISTRIBUTIONS = ("diffbot-mj", "mujoco", "numpy", "scipy", "matplotlib", "mcap", "mcap-protobuf-support",
                 "foxglove-schemas-protobuf", "protobuf", "zstandard")
#: a record's name -> the distributions that may provide it, first found wins. MuJoCo's engine,
#: bindings and libmujoco are the mujoco-core distribution (what this project installs); ``mujoco``
#: is the meta-package that adds Studio, and the whole of MuJoCo before the split
_PROVIDERS = {"mujoco": ("mujoco-core", "mujoco")}
#: what a string-only record (MCAP metadata) says when there is no commit to name
NO_COMMIT = "none (not a git checkout)"
#: git is asked at most this long [s] (a network file system can stall it)
_GIT_TIMEOUT_S = 10


def versions(dists: tuple[str, ...] = DISTRIBUTIONS, missing: str | None = None) -> dict[str, str]:
    """Python's and the given distributions' versions, from installed package metadata.

    Args:
        dists: distribution names (``"mujoco"``: the version of mujoco-core, else of mujoco).
        missing: the value of a distribution that is not installed; None leaves it out.

    Returns:
        ``{"python": "3.11.2", "diffbot-mj": "0.1.0", ...}``.
    """
    out = {"python": platform.python_version()}
    for name in dists:
        for dist in _PROVIDERS.get(name, (name,)):
            try:
                out[name] = metadata.version(dist)
                break
            except metadata.PackageNotFoundError:
                pass
        else:
            if missing is not None:
                out[name] = missing
    return out


def source_root() -> Path:
    """The folder holding the ``diffbot_mj`` package (a clone's top, or ``site-packages``).

    Returns:
        The folder, resolved.
    """
    return Path(__file__).resolve().parent.parent


def _git(root: Path, *args: str) -> str:
    return subprocess.run(["git", "-C", str(root), *args], capture_output=True, text=True, timeout=_GIT_TIMEOUT_S,
                          check=True).stdout.strip()


def git_commit(root: Path | None = None) -> str | None:
    """The source tree's commit (``-dirty`` with uncommitted changes to tracked files), or None.

    None when ``root`` (default :func:`source_root`) is not itself the top of a git work tree that
    tracks ``diffbot_mj/`` (an installed wheel, even one inside another repository), or where git
    is missing or cannot tell. Never prints.

    Args:
        root: the folder to ask about; None: :func:`source_root`.

    Returns:
        The commit's hash, with ``-dirty`` appended when tracked files changed; or None.
    """
    root = (source_root() if root is None else Path(root)).resolve()
    if not (root / ".git").exists():       # a clone has .git (a folder, or a file in a worktree)
        return None
    try:
        top = Path(_git(root, "rev-parse", "--show-toplevel")).resolve()
        if top != root:
            return None
        _git(root, "ls-files", "--error-unmatch", "diffbot_mj/__init__.py")
        head = _git(root, "rev-parse", "HEAD")
        dirty = _git(root, "status", "--porcelain", "--untracked-files=no")
    except (OSError, subprocess.SubprocessError):
        return None
    return (head + ("-dirty" if dirty else "")) or None


def collect(dists: tuple[str, ...] = DISTRIBUTIONS) -> dict[str, str]:
    """:func:`versions` plus ``git_commit``: every value a string, as MCAP metadata needs.

    A missing distribution is ``"not installed"``; ``git_commit`` is :data:`NO_COMMIT` when there is none.

    Args:
        dists: the distributions whose versions are listed.

    Returns:
        {distribution: version, ..., "git_commit": commit}.
    """
    out = versions(dists, missing="not installed")
    out["git_commit"] = git_commit() or NO_COMMIT
    return out
