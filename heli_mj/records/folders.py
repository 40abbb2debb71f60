"""Output folders that are never shared and never overwritten.

Every command that writes a folder (``run``, ``study``, ``falsify``, ``boundary``,
``sensitivity``, ``compare``, ``lab``, ``paper``) claims it with :func:`claim_folder`
first, and holds the claim for its whole life. The rule is the same for all:

- the folder is new, or empty (dotfiles count as content: a fresh git repository or
  a home folder is not empty), or one that this same command made before (its marker
  file :data:`MARKER` says which command) and that the command can resume or redo;
- the claim is an exclusive ``fcntl.flock`` on :data:`LOCK` inside the folder, which a
  second process sees at once (and which the OS releases even after ``kill -9``): two
  commands started together on one folder cannot both write; the second is refused
  with one line.

A refusal is bad input (:class:`FolderError`, an ``InputError`` and a ``ValueError``, as a
``ConfigError`` is: exit 2) and writes
nothing into the folder (a lock file it had to create is removed again).
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import os
import shutil
from collections.abc import Iterable
from pathlib import Path
from typing import IO

from heli_mj.errors import InputError
from heli_mj.records.files import atomic_write

#: The marker a command leaves in a folder it made: ``{"command": NAME}``.
MARKER = ".heli-mj.json"
#: The lock file of a folder (flock, held while a command writes there).
LOCK = ".heli-mj.lock"
#: The lock file of studies made before the marker existed.
LEGACY_LOCK = ".lock"


class FolderError(ValueError, InputError):
    """An output folder that this command may not write into (one line)."""


class FolderClaim:
    """A claimed folder: the lock is held until :meth:`release` (or the process ends)."""

    def __init__(self, path: Path, command: str, lock: IO[str], made: bool) -> None:
        self.path = path
        self.command = command
        self._lock: IO[str] | None = lock
        self._made = made  # the folder did not exist before the claim

    def release(self) -> None:
        """Release the lock; a folder left holding only the marker and the lock (a job
        stopped before it wrote anything) is left as it was found."""
        if self._lock is None:
            return
        try:
            names = {p.name for p in self.path.iterdir()}
            if names <= {MARKER, LOCK}:
                for name in (MARKER, LOCK):  # the lock last, still held
                    with contextlib.suppress(FileNotFoundError):
                        (self.path / name).unlink()
                if self._made:
                    with contextlib.suppress(OSError):
                        self.path.rmdir()
        except OSError:
            pass
        finally:
            self._lock.close()
            self._lock = None

    def __enter__(self) -> FolderClaim:
        return self

    def __exit__(self, *exc: object) -> None:
        self.release()


def marker_command(folder: Path) -> str | None:
    """The command whose marker ``folder`` holds, or None (no marker, or not one of ours)."""
    try:
        data = json.loads((Path(folder) / MARKER).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    command = data.get("command") if isinstance(data, dict) else None
    return command if isinstance(command, str) else None


def claim_folder(
    out: str | Path,
    command: str,
    *,
    resumable: bool = False,
    replace: Iterable[str] | None = None,
    legacy: Iterable[str] = (),
    option: str = "--out",
) -> FolderClaim:
    """Claim ``out`` for ``command`` (see the module docstring); returns the held claim.

    Args:
        out: The folder (created with its parents if missing).
        command: The command's name, written into the marker and compared with it.
        resumable: The command resumes a folder it made before (studies, searches,
            ``lab``, ``paper``); otherwise such a folder is refused too.
        replace: Names the command may remove to redo its work in a folder it made (a
            study's logged run redone after a kill): the folder is accepted if it holds
            only these (and files named ``.*.partial``), which are removed.
        legacy: Names that mark a folder this command made before markers existed
            (``study.sqlite``): accepted like a marker.
        option: The option that named the folder, for the message.

    Raises:
        FolderError: Not a folder, not empty and not this command's, or in use.
    """
    out = Path(out)
    if str(out) in ("", "."):
        raise FolderError(f"{option}: give a folder (the current folder is not one)")
    try:
        if out.is_symlink() and not out.is_dir():
            raise FolderError(f"{option} {out}: a broken symbolic link")
        if out.exists() and not out.is_dir():
            raise FolderError(f"{option} {out}: exists and is not a folder")
        made = not out.exists()
    except OSError as exc:  # a name too long, a loop of links
        raise FolderError(f"{option} {out}: cannot be a folder ({exc.strerror or exc})") from None
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise FolderError(f"{option} {out}: cannot write there ({exc.strerror or exc})") from None
    lock_path = out / LOCK
    created = not lock_path.exists()
    try:
        lock = open(lock_path, "a+")  # noqa: SIM115 - held by the claim
    except OSError as exc:
        raise FolderError(f"{option} {out}: cannot write there ({exc.strerror or exc})") from None
    try:
        try:
            fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            held = marker_command(out) or "command"
            created = False  # the other process's lock file
            raise FolderError(
                f"{option} {out}: another heli-mj {held} is writing in this "
                "folder right now; wait for it or choose another folder"
            ) from None
        try:  # the lock file may have been removed by a claim released meanwhile
            same = os.fstat(lock.fileno()).st_ino == os.stat(lock_path).st_ino
        except FileNotFoundError:
            same = False
        if not same:
            created = False
            raise FolderError(
                f"{option} {out}: another heli-mj command claimed this folder "
                "at the same moment; choose another folder"
            )
        _check_contents(out, command, resumable, replace, legacy, option)
        if marker_command(out) != command:
            atomic_write(out / MARKER, json.dumps({"command": command}) + "\n")
    except BaseException:
        lock.close()
        if created:
            with contextlib.suppress(OSError):
                lock_path.unlink()
        raise
    return FolderClaim(out, command, lock, made)


def _check_contents(
    out: Path,
    command: str,
    resumable: bool,
    replace: Iterable[str] | None,
    legacy: Iterable[str],
    option: str,
) -> None:
    names = sorted(p.name for p in out.iterdir() if p.name != LOCK)
    owner = marker_command(out)
    if not names or (names == [MARKER] and owner == command):
        return  # new, or claimed before by this command and left empty
    if owner is None and MARKER not in names and set(legacy) & set(names):
        owner = command  # made by this command before markers existed
    if owner is not None and owner != command:
        what = (
            "the runs of a search (falsify, boundary or sensitivity)"
            if owner == "search"
            else f"the output of 'heli-mj {owner}'"
        )
        raise FolderError(f"{option} {out}: holds {what}; choose a new folder")
    if owner == command and resumable:
        return
    if replace is not None and (owner == command or MARKER not in names):
        allowed = set(replace) | {MARKER, LEGACY_LOCK}
        foreign = [
            n
            for n in names
            if n not in allowed and not (n.startswith(".") and n.endswith(".partial"))
        ]
        if not foreign:
            for n in names:
                if n in (MARKER, LEGACY_LOCK):
                    continue
                p = out / n
                if p.is_dir() and not p.is_symlink():
                    shutil.rmtree(p)
                else:
                    p.unlink()
            return
    if owner == command:
        raise FolderError(
            f"{option} {out}: exists and is not empty (it holds an earlier "
            f"'heli-mj {command}' output, which is never overwritten); choose a "
            "new folder"
        )
    shown = ", ".join(names[:3]) + (f" and {len(names) - 3} more" if len(names) > 3 else "")
    raise FolderError(
        f"{option} {out}: exists and is not empty (it holds {shown}); heli-mj "
        "never writes into a folder it did not make (choose a new one)"
    )


__all__ = ["LOCK", "MARKER", "FolderClaim", "FolderError", "claim_folder", "marker_command"]
