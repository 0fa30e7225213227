"""The run log's file on disk without a user-space buffer (:class:`DirectFile`): every record written outside a
chunk is in the OS the moment it is written, so a SIGKILL loses only the open chunk."""

from __future__ import annotations

import os


__all__ = ["DirectFile"]


class DirectFile:
    """A write-only file without a user-space buffer (what :class:`diffbot_mj.mcaplog._mcapfile.RunWriter` writes to).

    Args:
        path: truncated or created.
    """

    def __init__(self, path) -> None:
        self.path = os.fspath(path)
        self._fd = os.open(self.path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
        self._pos = 0

    def write(self, data) -> int:
        view = memoryview(data).cast("B")
        n_total = len(view)
        while view:
            try:
                n = os.write(self._fd, view)
            except OSError as e:             # name the file (a full disk's ENOSPC carries no path)
                raise OSError(e.errno, e.strerror, self.path) from None
            view = view[n:]
        self._pos += n_total
        return n_total

    def tell(self) -> int:
        return self._pos

    def flush(self) -> None:
        """Nothing is buffered here (fsync is not asked for: a killed process, not a lost disk)."""

    def close(self) -> None:
        if self._fd >= 0:
            os.close(self._fd)
            self._fd = -1

    @property
    def closed(self) -> bool:
        return self._fd < 0

