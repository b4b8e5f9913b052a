"""Where a command may write, and how: output paths refused before anything is touched, and
outputs that appear whole or not at all (docs/how-to/outputs-and-failures.md).

    check_file_output(out, inputs=[bundle, data])                  # OutputError: exit status 2
    replace_files([(out, lambda path: pq.write_table(table, path))], "the predictions")
    with replace_folder(out, BUNDLE, inputs=[store]) as folder:     # a temporary sibling,
        write_everything_into(folder)                               # swapped in on a clean exit

A path is refused (`OutputError`) when it is, or lies inside, one of the command's inputs (after
resolving symlinks), when a folder output holds an input, and when it is of the wrong kind: a
folder where a file is written, a file where a folder is written, a non-empty folder that is not
of the output's kind (`FolderKind`: its marker file is missing) or that holds files the writer
does not write (replacing it would delete them). An `OSError` while writing (a full disk, a
read-only folder) becomes a `WriteError` that names the output and what was being written;
`svae_lab.core.cli.run_command` prints either as one line, exit status 2 and 1.

Single files are written to a hidden temporary sibling and renamed over their path; folders into
a hidden sibling, swapped in with `svae_lab.core.swap` (the old folder is moved aside whole and
deleted only once the new one is in place, and what a killed writer left is recovered by the
next). On any failure the previous output is intact and no temporary file is left.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from collections.abc import Callable, Iterable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

from svae_lab.core.swap import CONTENT, move_into_place, new_sibling, recover_interrupted


class OutputError(ValueError):
    """An output path the command must not write; the message names it and says why."""


class WriteError(OSError):
    """Writing an output failed; the message names the output and what was being written."""

    def __init__(self, path: Path, what: str, cause: OSError, note: str = "") -> None:
        super().__init__(cause.errno, cause.strerror or str(cause), str(path))
        where = f" ({cause.filename})" if cause.filename and cause.filename != str(path) else ""
        self.message = f"{path}: could not write {what}: {cause.strerror or cause}{where}{note}"

    def __str__(self) -> str:
        return self.message


@dataclass(frozen=True)
class FolderKind:
    """A folder output: what it is called, the file that marks a complete one (written last) and
    every name a writer of it puts there."""

    what: str
    marker: str
    names: frozenset[str]


def _real(path: Path) -> Path:
    return Path(os.path.realpath(path))


def _within(path: Path, folder: Path) -> bool:
    return path == folder or folder in path.parents


def check_not_an_input(out: Path, inputs: Iterable[Path], folder: bool = False) -> None:
    """Refuse an `out` that is, or lies inside, one of `inputs`; for a `folder` output also one
    that holds an input (replacing it would delete what is read)."""
    real = _real(out)
    for source in inputs:
        source_real = _real(source)
        if real == source_real:
            raise OutputError(f"{out}: is the input {source}; writing there would destroy it")
        if _within(real, source_real):
            raise OutputError(
                f"{out}: lies inside the input {source}; writing there would change what is read"
            )
        if folder and _within(source_real, real):
            raise OutputError(
                f"{out}: holds the input {source}; replacing the folder would delete it"
            )


def check_file_output(out: Path, inputs: Iterable[Path] = ()) -> None:
    """Refuse a file output that is a folder, or an input (`check_not_an_input`)."""
    if out.is_dir():
        raise OutputError(f"{out}: is a folder; give the path of the file to write")
    if out.is_symlink() and not out.exists():
        raise OutputError(f"{out}: a symlink that leads nowhere (or a loop of symlinks)")
    check_not_an_input(out, inputs)


def check_folder_output(out: Path, kind: FolderKind, inputs: Iterable[Path] = ()) -> None:
    """Refuse a folder output that is a file, holds or lies in an input, or is a non-empty folder
    that is not `kind` or holds files that `kind`'s writer does not write."""
    if out.is_symlink() and not out.exists():
        raise OutputError(f"{out}: a symlink that leads nowhere (or a loop of symlinks)")
    if out.exists() and not out.is_dir():
        raise OutputError(f"{out}: exists and is not a folder; {kind.what} is a folder")
    check_not_an_input(out, inputs, folder=True)
    if not out.is_dir():
        return
    names = {entry.name for entry in out.iterdir()}
    if names and kind.marker not in names:
        raise OutputError(
            f"{out}: not empty and not {kind.what} (no {kind.marker}); choose a new or empty "
            "folder: nothing else is ever replaced"
        )
    if extra := sorted(names - kind.names):
        raise OutputError(
            f"{out}: holds {extra}, which {kind.what} does not contain; replacing the folder "
            "would delete them: move them, or choose a new folder"
        )


@contextmanager
def writing(
    path: Path, what: str, note: str = "", stand_ins: dict[Path, Path] | None = None
) -> Iterator[None]:
    """Turn an `OSError` raised inside into a `WriteError` naming `path` and `what`; the file it
    names is shown where it was to go (`stand_ins`: temporary paths → the paths they are for)."""
    try:
        yield
    except WriteError:
        raise
    except OSError as error:
        if isinstance(error.filename, str | bytes | Path):
            error.filename = _stood_for(Path(os.fsdecode(error.filename)), stand_ins or {})
        raise WriteError(path, what, error, note) from error


def _stood_for(path: Path, stand_ins: dict[Path, Path]) -> str:
    for temporary, final in stand_ins.items():
        if _within(path, temporary):
            return str(final / path.relative_to(temporary))
    return str(path)


KEPT = "; what was there before is unchanged"
"""The end of a `WriteError`'s message where the output is replaced whole or not at all."""


def replace_files(
    parts: list[tuple[Path, Callable[[Path], None]]],
    what: str,
    remove: Iterable[Path] = (),
    note: str = KEPT,
) -> None:
    """Each `write(temporary)` of the (path, write) `parts` to a hidden sibling of its path; once
    all are written, the files of `remove` go and each is renamed over its path. A failed write
    leaves every path as it was and no temporary file behind (`WriteError` on an `OSError`,
    its message ending in `note`)."""
    temporaries: dict[Path, Path] = {}
    try:
        with writing(parts[0][0], what, note, temporaries):
            for path, write in parts:
                path.parent.mkdir(parents=True, exist_ok=True)
                # the suffix kept: writers that choose a format by it (matplotlib) still can
                handle, name = tempfile.mkstemp(
                    prefix=f".{path.stem}.", suffix=path.suffix, dir=path.parent
                )
                os.close(handle)
                temporaries[Path(name)] = path
                write(Path(name))
            for path in remove:
                path.unlink(missing_ok=True)
            for temporary, path in temporaries.items():
                os.replace(temporary, path)
    finally:
        for temporary in temporaries:
            temporary.unlink(missing_ok=True)


@contextmanager
def replace_folder(out: Path, kind: FolderKind, inputs: Iterable[Path] = ()) -> Iterator[Path]:
    """An empty folder to write the new `out` into, swapped in whole when the block ends cleanly
    (`kind.marker` must be written last); after any failure `out` is as it was and the folder
    is gone. `out` is checked first (`check_folder_output`); a symlink is written through."""
    check_folder_output(out, kind, inputs)
    destination = _real(out)
    recover_interrupted(destination, marker=kind.marker)  # a swap a killed writer left half-done
    partial: Path | None = None
    stand_ins: dict[Path, Path] = {}
    try:
        with writing(out, kind.what, KEPT, stand_ins):
            destination.parent.mkdir(parents=True, exist_ok=True)
            partial = new_sibling(destination, "partial")
            stand_ins[partial / CONTENT] = out
            (partial / CONTENT).mkdir()
            yield partial / CONTENT
            check_folder_output(out, kind, inputs)  # again: time has passed
            move_into_place(partial, destination)
    finally:
        if partial is not None:
            shutil.rmtree(partial, ignore_errors=True)
