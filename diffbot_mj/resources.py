"""Where the package data is: the MJCF robot and the Foxglove layout.

The repository keeps them at its top level (``mjcf/``, ``foxglove/``); the wheel
carries them inside the package as ``diffbot_mj/mjcf`` and
``diffbot_mj/foxglove`` (pyproject.toml, ``wheel.packages``), and an editable
install maps those two names onto the source folders. So both are found the
same way in every install, through :mod:`importlib.resources`, never relative
to this file.
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path

from .errors import UsageError


__all__ = ["DataError", "data_path", "mjcf_dir", "layout_path", "closed_loop_layout_path"]


class DataError(UsageError):
    """A package-data folder or file is missing: the installation is broken (named; exit 2)."""


def data_path(name: str, *parts: str) -> Path:
    """The file or folder ``diffbot_mj/<name>/<parts...>`` of the package data, on disk.

    ``name`` is a data folder without ``__init__.py`` (a namespace sub-package
    of diffbot_mj: a plain folder in the wheel, the top-level source folder in
    an editable install). MuJoCo opens files by name and resolves
    ``<include>`` relative to them, so this is a real path, not a zip member
    (wheels install unzipped).

    Args:
        name: the data folder, e.g. ``mjcf``.
        *parts: the path inside it, one component each.

    Returns:
        The existing path on disk.

    Raises:
        DataError: it is not installed.
    """
    where = "/".join(("diffbot_mj", name) + parts)
    try:
        tr = resources.files(f"diffbot_mj.{name}")
    except ModuleNotFoundError:
        raise DataError(f"package data {where} is not installed; reinstall diffbot-mj") from None
    for part in parts:
        tr = tr / part
    path = Path(str(tr))
    if not path.exists():
        raise DataError(f"package data {where} is missing (looked at {path}); reinstall diffbot-mj")
    return path


def mjcf_dir() -> Path:
    """The robot's MJCF folder (``scene.xml``, ``diffbot.xml``, ``diffbot_plugin.xml``).

    Returns:
        The folder on disk.

    Raises:
        DataError: it is not installed.
    """
    return data_path("mjcf", "diffbot", "scene.xml").parent


def layout_path() -> Path:
    """The Foxglove layout file of a run (``diffbot-layout.json``), where it is installed.

    Returns:
        The file on disk.

    Raises:
        DataError: it is not installed.
    """
    return data_path("foxglove", "diffbot-layout.json")


def closed_loop_layout_path() -> Path:
    """The Foxglove layout of a closed-loop run (``diffbot-closed-loop-layout.json``), where it is installed.

    Returns:
        The file on disk.

    Raises:
        DataError: it is not installed.
    """
    return data_path("foxglove", "diffbot-closed-loop-layout.json")
