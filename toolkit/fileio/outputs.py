"""Where an output may go: a file in the way, whole-folder overwrite, one writer per folder.

Part of :mod:`toolkit.fileio`; import from there.
"""

from __future__ import annotations

import os
import shutil
import threading
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any


def check_output_location(out: str | os.PathLike, inputs: Mapping[str, str | os.PathLike | None], *,
                          replaces: bool = False, error: type[ValueError] = ValueError) -> Path:
    """Refuse an output path that would write over a command's own inputs.

    ``out`` (a folder or a file, existing or not; links resolved) must not be the
    filesystem root, nor any of ``inputs`` (name -> path; None entries are skipped),
    nor lie inside one: a take written into its own footage folder, renders into the
    take's ``images/``, keypoints into a camera folder. With ``replaces`` (an output
    that is swapped in whole, ``--overwrite``), ``out`` must not hold an input either:
    replacing it would delete the input.

    Returns
    -------
    pathlib.Path
        ``out`` as given.

    Raises
    ------
    error
        Naming ``out`` and the input.
    """
    o = Path(os.fspath(out))
    r = o.resolve()
    if r == Path(r.anchor):
        raise error(f"{o}: is the filesystem root; give a folder of its own")
    for name, given in inputs.items():
        if given is None:
            continue
        i = Path(os.fspath(given)).resolve()
        if r == i:
            raise error(f"{o}: is the {name} itself ({given}); give another output")
        if i in r.parents:
            raise error(f"{o}: lies inside the {name} ({given}); give an output outside it")
        if replaces and r in i.parents:
            raise error(f"{o}: holds the {name} ({given}), which replacing it would delete; give another output")
    return o


def file_in_the_way(path: str | os.PathLike) -> Path | None:
    """The first part of ``path``, from the root down and ``path`` itself last, that
    exists and is not a folder (a file, a device, a broken link): where a folder of
    ``path`` would have to be. None where there is no such part."""
    p = Path(os.fspath(path))
    for q in (*reversed(p.parents), p):
        if os.path.lexists(q) and not q.is_dir():
            return q
    return None


def explain_os_error(exc: OSError) -> str:
    """One line for a user saying what an ``OSError`` means, naming the file.

    A folder that could not be made because a file stands where it or one of its parents
    must be (errno's ``[Errno 17] File exists`` or ``[Errno 20] Not a directory``, from
    any ``mkdir`` or ``open`` of an output) says so: ``cannot create OUT/x: OUT is a
    file, not a folder``. Any other error is its own text.
    """
    if isinstance(exc, (FileExistsError, NotADirectoryError)):
        for name in (exc.filename, exc.filename2):
            if name is None:
                continue
            target = Path(os.fsdecode(name))
            q = file_in_the_way(target)
            if q is None:
                continue
            if q.is_file():
                what = "a file, not a folder"
            elif q.is_symlink() and not q.exists():
                what = "a broken link, not a folder"
            else:
                what = "not a folder (a device, pipe or socket)"
            if q == target:
                return f"cannot create the folder {target}: it is {what}" if isinstance(exc, FileExistsError) \
                    else f"{target}: is {what}"
            return f"cannot create {target}: {q} is {what}"
    return " ".join(str(exc).split()) or type(exc).__name__


def check_real_folders(folder: str | os.PathLike, names: Sequence[str], *,
                       error: type[ValueError] = ValueError) -> None:
    """Refuse symbolic links among the sub-folders ``names`` of an output ``folder``:
    a command that writes and deletes files in them must not do so through a link into
    another folder."""
    d = Path(os.fspath(folder))
    for n in names:
        if (d / n).is_symlink():
            raise error(f"{d / n}: is a symbolic link; studiocap writes and deletes files only in real folders "
                        "of its output (remove the link)")


# -- replacing a folder ----------------------------------------------------------------
class replace_folder:
    """Build a folder beside ``path`` and swap it in when done (a whole-folder overwrite).

    ``staging`` is a new, empty hidden sibling folder; write everything there, then call
    :meth:`commit`: the old folder (if any) is renamed aside, the new one renamed to
    ``path``, and the old one deleted. The deletion removes links inside the old folder
    and never follows them (``shutil.rmtree`` does not descend into linked folders), so
    nothing outside it is touched. :meth:`abort` deletes the staging folder and leaves
    the old one as it was; a crash before :meth:`commit` also leaves the old one intact
    (the staging folder stays behind as ``.NAME.new-PID``).

    Raises
    ------
    ValueError
        If ``path`` is a symbolic link (the link is not replaced, nor its target).
    """

    def __init__(self, path: str | os.PathLike) -> None:
        self.path = Path(os.fspath(path))
        if self.path.is_symlink():
            raise ValueError(f"{self.path}: is a symbolic link; refusing to replace it (give the real folder)")
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.staging = self.path.with_name(f".{self.path.name}.new-{os.getpid()}-{threading.get_ident()}")
        if os.path.lexists(self.staging):
            _remove_tree(self.staging)
        self.staging.mkdir()
        self.done = False

    def commit(self) -> Path:
        """Swap the staging folder in at ``path``; delete the old folder. Returns ``path``."""
        if self.done:
            return self.path
        old = None
        if os.path.lexists(self.path):
            old = self.path.with_name(f".{self.path.name}.old-{os.getpid()}-{threading.get_ident()}")
            os.replace(self.path, old)
        os.replace(self.staging, self.path)
        self.done = True
        if old is not None:
            _remove_tree(old)
        return self.path

    def abort(self) -> None:
        """Delete the staging folder; the old folder stays as it was."""
        if not self.done:
            _remove_tree(self.staging)
            self.done = True


def _remove_tree(p: Path) -> None:
    if p.is_symlink() or not p.is_dir():
        p.unlink(missing_ok=True)
    else:
        shutil.rmtree(p)


# -- one writer per output folder ------------------------------------------------------
class OutputLocked(OSError):
    """Another process holds the lock of an output folder (:class:`OutputLock`)."""


class OutputLock:
    """An exclusive lock on the output folder ``path``, held while a command writes it.

    The lock is ``fcntl.flock`` on the file ``.NAME.lock`` beside the folder (in its
    parent, so that a folder swapped in by :class:`replace_folder` keeps it). A second
    lock of the same folder, from any process, raises :class:`OutputLocked` naming the
    folder and the holder's pid at once (it does not wait). The kernel drops the lock of
    a process that dies, even by SIGKILL, so a stale lock file of a dead process never
    blocks: it is simply locked again. The file is opened without following a link.
    Reentrant within one process (nested writers of the same folder, e.g. a session
    and its take, share it).

    Use as a context manager, or :meth:`acquire` and :meth:`release`.
    """

    _held: dict[str, list[Any]] = {}
    _guard = threading.Lock()

    def __init__(self, path: str | os.PathLike, *, what: str = "output folder") -> None:
        self.path = Path(os.path.abspath(os.fspath(path)))
        self.lock_path = self.path.with_name(f".{self.path.name}.lock")
        self.what = what
        self._mine = False

    def acquire(self) -> "OutputLock":
        import fcntl

        key = str(self.lock_path)
        with OutputLock._guard:
            held = OutputLock._held.get(key)
            if held is not None:  # this process holds it already
                held[1] += 1
                self._mine = True
                return self
            self.lock_path.parent.mkdir(parents=True, exist_ok=True)
            for _ in range(5):
                try:
                    fd = os.open(key, os.O_RDWR | os.O_CREAT | getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_CLOEXEC", 0), 0o644)
                except OSError as exc:
                    raise OSError(f"{self.path}: cannot lock the {self.what} ({self.lock_path.name}: "
                                  f"{exc.strerror or exc})") from None
                try:
                    fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                except BlockingIOError:
                    try:
                        pid = os.pread(fd, 32, 0).decode("ascii", "replace").strip() or "?"
                    except OSError:
                        pid = "?"
                    os.close(fd)
                    raise OutputLocked(f"{self.path}: another studiocap process (pid {pid}) is writing this "
                                       f"{self.what}; wait for it to end (or stop it) and try again") from None
                except OSError as exc:
                    os.close(fd)
                    raise OSError(f"{self.path}: cannot lock the {self.what}: {exc.strerror or exc}") from None
                # the holder before us may have removed the file after we opened it: lock the file on disk
                try:
                    same = os.stat(key, follow_symlinks=False).st_ino == os.fstat(fd).st_ino
                except FileNotFoundError:
                    same = False
                if same:
                    os.ftruncate(fd, 0)
                    os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
                    OutputLock._held[key] = [fd, 1]
                    self._mine = True
                    return self
                os.close(fd)
            raise OutputLocked(f"{self.path}: cannot lock the {self.what} (its lock file keeps changing)")

    def release(self) -> None:
        if not self._mine:
            return
        key = str(self.lock_path)
        with OutputLock._guard:
            self._mine = False
            held = OutputLock._held.get(key)
            if held is None:
                return
            held[1] -= 1
            if held[1] > 0:
                return
            del OutputLock._held[key]
            try:
                os.unlink(key)  # while still holding it: a waiter re-checks the inode
            except OSError:
                pass
            os.close(held[0])

    def __enter__(self) -> "OutputLock":
        return self.acquire()

    def __exit__(self, *exc: Any) -> None:
        self.release()
