"""Where a command writes: ``--out`` is a folder, checked before any work, written whole.

Every command that writes files takes ``--out DIR``.  The files a command once
wrote to a file named by ``--out`` (``sweep --out X.parquet``, ``plan --out
X.csv``) or to a positional folder (``export c DIR``) are still written there:
:func:`out_target` reads such an old spelling as it was meant and leaves a note
for the command to print once it is done.
"""

from __future__ import annotations

import argparse
import os
import shutil
import signal
import tempfile
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from sheetsteer.scenario import ConfigError


def note(args: argparse.Namespace, text: str) -> None:
    """Queue a one-line note; :func:`sheetsteer.cli.main` prints it after the command."""
    notes = getattr(args, "notes", None)
    if notes is None:
        notes = args.notes = []
    notes.append(text)


@dataclass(frozen=True)
class OutTarget:
    """A command's output: its folder and its main file in it."""

    folder: Path
    file: Path
    old_spelling: bool  # --out named the file itself, as it once did

    def beside(self, name: str) -> Path:
        """A further file: ``folder/name``, or ``<file stem>_name`` for an old spelling."""
        if self.old_spelling:
            return self.file.with_name(f"{self.file.with_suffix('').name}_{name}")
        return self.folder / name


def out_target(args: argparse.Namespace, name: str, old_suffixes: tuple[str, ...]) -> OutTarget:
    """Resolve ``--out`` to the folder and file a command writes, checked before any work.

    Parameters
    ----------
    args : argparse.Namespace
        Its ``out`` is the folder (``DIR``, made if missing, its file then ``DIR/name``)
        or, ending in one of ``old_suffixes`` and not an existing folder, the file
        itself, as ``--out`` once was: that is written as before, with a note.
    name : str
        The main file's name inside the folder.
    old_suffixes : tuple of str
        Lower-case suffixes that make ``--out`` the old spelling.

    Raises
    ------
    ConfigError
        An empty ``--out``, a file where a folder must be, or a folder not writable.
    """
    text = args.out
    path = Path(text) if text.strip() else None
    if path is not None and path.suffix.lower() in old_suffixes and not path.is_dir():
        out = check_out_file(text)
        note(args, f"--out is a folder now (`--out {out.with_suffix('')}` writes "
             f"{out.with_suffix('') / name}); {out} was read as the file name it once was, "
             "and written as before")
        return OutTarget(out.parent, out, True)
    folder = check_out_dir(text)
    return OutTarget(folder, folder / name, False)


@contextmanager
def made_folders(folder: Path) -> Iterator[None]:
    """Remove the folders made for ``folder`` again if the block fails leaving them empty."""
    made = _missing_dirs(folder)
    try:
        yield
    except BaseException:
        for d in made:  # innermost first; a folder that holds something stays
            try:
                d.rmdir()
            except OSError:
                break
        raise


@contextmanager
def _sigint_held() -> Iterator[None]:
    """Hold a Ctrl-C until the block (a few renames) is done, then raise it."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    caught: list[int] = []
    old = signal.signal(signal.SIGINT, lambda *_: caught.append(1))
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, old)
    if caught:
        raise KeyboardInterrupt


def _missing_dirs(folder: Path) -> list[Path]:
    """The folders that creating ``folder`` would create, innermost first."""
    out = []
    while not folder.exists():
        out.append(folder)
        folder = folder.parent
    return out


def write_outputs(out: Path, files: dict[str, Any], remove: tuple[str, ...] = ()) -> None:
    """Write a run's files to ``out`` all at once, or not at all.

    ``files`` maps a name to a writer ``f(path)``.  Everything is written into
    a staging folder inside ``out`` first and then renamed into place with
    Ctrl-C held, so an interruption or an error leaves ``out`` as it was (and
    removes any folder made for it).  ``remove`` names stale files to delete.
    """
    made = _missing_dirs(out)
    committed = False
    try:
        out.mkdir(parents=True, exist_ok=True)
        stage = Path(tempfile.mkdtemp(prefix=".sheetsteer-partial-", dir=out))
        try:
            for name, write in files.items():
                write(stage / name)
            with _sigint_held():
                for name in files:
                    os.replace(stage / name, out / name)
                for name in remove:
                    (out / name).unlink(missing_ok=True)
                committed = True
        finally:
            shutil.rmtree(stage, ignore_errors=True)
    finally:
        if not committed:
            for d in made:
                try:
                    d.rmdir()
                except OSError:
                    break


def write_text_file(out: Path, text: str) -> None:
    """Write one text file atomically, its folder made (and removed again on a failure)."""
    from sheetsteer.files import write_text_atomic

    try:
        with made_folders(out.parent):
            out.parent.mkdir(parents=True, exist_ok=True)
            write_text_atomic(out, text)
    except OSError as exc:
        raise ConfigError(f"cannot write --out {out}: {exc.strerror or exc}") from None


def check_out_dir(text: str, what: str = "--out") -> Path:
    """Validate --out before any work: it must be (or be creatable as) a writable folder."""
    if not text.strip():
        raise ConfigError(f"{what} must name a folder, got an empty string")
    out = Path(text)
    if out.exists() and not out.is_dir():
        raise ConfigError(f"{what} {out} exists and is not a folder")
    parent = out
    while not parent.exists():
        parent = parent.parent
    if not parent.is_dir():
        raise ConfigError(f"{what} {out}: {parent} is a file, not a folder")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise ConfigError(f"{what} {out}: {parent} is not writable")
    return out


def check_out_file(text: str) -> Path:
    """Validate a file's --out before any work: a file name in a writable folder."""
    if not text.strip():
        raise ConfigError("--out must name a file, got an empty string")
    out = Path(text)
    if out.is_dir():
        raise ConfigError(f"--out {out} is a folder; give a file name")
    if out.parent.exists() and not out.parent.is_dir():
        raise ConfigError(f"--out {out}: {out.parent} is a file, not a folder")
    check_out_dir(str(out.parent), f"--out {out}: the folder")
    return out
