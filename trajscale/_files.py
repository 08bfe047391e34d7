"""Reading input files that may be hostile: regular files only, capped in size.

``open(path).read()`` on ``/dev/zero`` reads until memory runs out, on a FIFO
it waits for a writer forever, on a growing file it reads what it can. Every
file trajscale reads (configs, URDFs, the meshes a replay embeds) goes
through :func:`read_capped` or :func:`check_regular` instead: the file is
opened without blocking, must be a regular file, and is read up to a cap.
"""

from __future__ import annotations

import os
import stat

__all__ = ["InputFileError", "check_regular", "read_capped", "write_text"]


class InputFileError(Exception):
    """A file that cannot be read as asked; the message says why, in words.

    The callers turn it into the :class:`~trajscale.TrajscaleError` of their
    kind, with their key and hint.
    """


def _kind(mode: int) -> str:
    for test, name in (
        (stat.S_ISDIR, "a directory"),
        (stat.S_ISFIFO, "a pipe (FIFO)"),
        (stat.S_ISCHR, "a character device"),
        (stat.S_ISBLK, "a block device"),
        (stat.S_ISSOCK, "a socket"),
    ):
        if test(mode):
            return name
    return "not a regular file"


def _size(n: int) -> str:
    for unit, scale in (("GiB", 2**30), ("MiB", 2**20), ("KiB", 2**10)):
        if n >= scale:
            return f"{n / scale:.4g} {unit}"
    return f"{n} bytes"


def check_regular(path: str | os.PathLike, limit: int) -> int:
    """Check that ``path`` is a regular file of at most ``limit`` bytes.

    For files another library opens (a mesh loader): ``stat`` never blocks.

    Returns:
        The size [bytes].

    Raises:
        FileNotFoundError: No such file.
        InputFileError: Not a regular file, or too large.
    """
    try:
        st = os.stat(path)
    except FileNotFoundError:
        raise
    except OSError as exc:
        raise InputFileError(f"cannot read it: {exc.strerror}") from None
    if not stat.S_ISREG(st.st_mode):
        raise InputFileError(f"{_kind(st.st_mode)}, not a regular file")
    if st.st_size > limit:
        raise InputFileError(
            f"{_size(st.st_size)}, more than the {_size(limit)} allowed"
        )
    return st.st_size


def read_capped(path: str | os.PathLike, limit: int) -> bytes:
    """The bytes of a regular file of at most ``limit`` bytes.

    The file is opened with ``O_NONBLOCK`` (a FIFO does not wait for a
    writer), checked with ``fstat`` on the open descriptor (no race with a
    rename), and read to at most ``limit + 1`` bytes (a file growing while
    it is read is still refused).

    Raises:
        FileNotFoundError: No such file.
        InputFileError: Not a regular file, too large, or unreadable.
    """
    flags = os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_NOCTTY", 0)
    try:
        fd = os.open(path, flags)
    except FileNotFoundError:
        raise
    except IsADirectoryError:
        raise InputFileError("a directory, not a regular file") from None
    except OSError as exc:
        raise InputFileError(f"cannot read it: {exc.strerror}") from None
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            raise InputFileError(f"{_kind(st.st_mode)}, not a regular file")
        if st.st_size > limit:
            raise InputFileError(
                f"{_size(st.st_size)}, more than the {_size(limit)} allowed"
            )
        chunks, total = [], 0
        while total <= limit:
            chunk = os.read(fd, min(1 << 20, limit + 1 - total))
            if not chunk:
                break
            chunks.append(chunk)
            total += len(chunk)
        if total > limit:
            raise InputFileError(f"grew past the {_size(limit)} allowed while read")
        return b"".join(chunks)
    except OSError as exc:
        raise InputFileError(f"cannot read it: {exc.strerror}") from None
    finally:
        os.close(fd)


def write_text(path: str | os.PathLike, text: str) -> None:
    """Write ``text`` (UTF-8) to ``path``, creating its folder.

    Raises:
        TrajscaleError: The folder or the file cannot be written.
    """
    from .exceptions import TrajscaleError

    try:
        folder = os.path.dirname(os.path.abspath(path))
        os.makedirs(folder, exist_ok=True)
        with open(path, "w", encoding="utf-8") as fh:
            fh.write(text)
    except OSError as exc:
        raise TrajscaleError(f"cannot write '{path}': {exc.strerror}") from None
