"""Output folders and files written as one transaction.

Every folder formationlab writes (``run``, ``compare`` and ``reproduce`` ``--out``,
:meth:`~formationlab.result.SimulationResult.save`) goes through a :class:`RunDir`:

1. **Checked first.** Before any work is done, the folder is created if needed and locked; an
   empty path, a path under a regular file, a folder that cannot be created or written (a
   read-only file system, ``/proc``, ``/sys``, no permission) is refused with a one-line
   :class:`~formationlab.errors.ConfigError` naming the path.
2. **Locked.** ``DIR/.formationlab.lock`` (:mod:`filelock`) is held while the folder is
   written, and removed at the end; a second formationlab process writing into the same folder
   is refused at once.
3. **Staged inside.** Files are written into a staging folder *inside* the target,
   ``DIR/.formationlab-staging-XXXXXXXX``, so moving them in never crosses a file system, even
   when ``DIR`` is a mount point.
4. **Swapped in.** On success each staged file replaces its namesake in ``DIR`` (``os.replace``,
   atomic per file), and files formationlab writes (:data:`OUTPUT_FILES`) that this run did not
   write are removed, so no report, plot or animation of an earlier run is left beside the new
   data. Any other file of ``DIR`` is left alone.
5. **Or rolled back.** On failure (an exception, Ctrl-C) the staging folder is removed, ``DIR``
   keeps its previous files, and a folder created by this transaction is removed again.

A staging folder or temporary file left by a killed run is removed by the next transaction on
that folder. :class:`OutputFile` does the same for a single file (``tune --out``), staged
beside it; :func:`atomic_path` writes one file atomically (the figures and animations).

Examples
--------
>>> import tempfile
>>> root = Path(tempfile.mkdtemp())
>>> with RunDir(root / "run") as out:
...     _ = (out.path / "metrics.json").write_text("{}")
>>> sorted(p.name for p in (root / "run").iterdir())
['metrics.json']
>>> RunDir("")
Traceback (most recent call last):
...
formationlab.errors.ConfigError: directory: got '', expected a directory path (it is empty)
"""

from __future__ import annotations

import contextlib
import glob
import os
import re
import secrets
import shutil
import tempfile
from collections.abc import Iterable, Iterator
from pathlib import Path
from types import TracebackType

from formationlab.errors import ConfigError

__all__ = [
    "LOCK_FILE",
    "OUTPUT_FILES",
    "STAGING_PREFIX",
    "OutputFile",
    "RunDir",
    "atomic_path",
    "check_path",
]

#: Every file name formationlab writes into an output folder: replaced, or removed when a new
#: run into the folder does not write it.
OUTPUT_FILES: frozenset[str] = frozenset({
    # SimulationResult.save
    "trajectory.parquet", "metrics.json", "scenario.yaml", "world.json",
    # viz.report.save_figures / write_report, viz.animation.animate (formationlab run)
    "trajectories.png", "errors.png", "heading_speed.png", "inputs.png", "report.html",
    "animation.gif", "animation.mp4",
    # formationlab compare
    "compare.csv", "compare_errors.png", "compare_trajectories.png",
    # formationlab reproduce
    "results.csv", "claims.csv",
})  # fmt: skip

LOCK_FILE = ".formationlab.lock"
STAGING_PREFIX = ".formationlab-staging-"
_TEMP_MARK = ".tmp"  # atomic_path: ".NAME.tmp-XXXXXXXX.SUFFIX" beside NAME
_WRITABLE = {
    "directory": "a directory formationlab can create and write into",
    "file": "a file formationlab can write, in a directory it can create",
}


def check_path(path: str | os.PathLike[str], field: str, *, kind: str = "directory") -> Path:
    """The absolute path of an output ``kind`` ("directory" or "file"), or a ConfigError.

    Refuses an empty path, a path with a NUL character, a path below a regular file, and an
    existing entry of the other kind. Nothing is created.

    Examples
    --------
    >>> import tempfile
    >>> tmp = tempfile.TemporaryDirectory()
    >>> check_path(Path(tmp.name) / "new" / "run", "--out") == Path(tmp.name) / "new" / "run"
    True
    >>> _ = (Path(tmp.name) / "notes.txt").write_text("")
    >>> try:
    ...     check_path(Path(tmp.name) / "notes.txt" / "run", "--out")
    ... except ConfigError as err:
    ...     print(err.field, err.expected)
    --out a directory path
    >>> tmp.cleanup()
    """
    text = os.fspath(path)
    if not str(text).strip():
        raise ConfigError(field, text, f"a {kind} path (it is empty)")
    if "\0" in str(text):
        raise ConfigError(field, text, f"a {kind} path without NUL characters")
    target = Path(os.path.abspath(text))
    if kind == "directory" and target.exists() and not target.is_dir():
        raise ConfigError(field, str(text), "a directory path", f"{target} is a file")
    if kind == "file" and target.is_dir():
        raise ConfigError(field, str(text), "a file path", f"{target} is a directory")
    ancestor = target.parent
    while not ancestor.exists() and ancestor != ancestor.parent:
        ancestor = ancestor.parent
    if not ancestor.is_dir():
        raise ConfigError(field, str(text), f"a {kind} path", f"{ancestor} is a file")
    return target


class _Transaction:
    """What folder and file transactions share: created folders, the lock, the rollback."""

    def __init__(self, field: str, text: str, kind: str):
        self.field = field
        self._text = text
        self._writable = _WRITABLE[kind]
        self._created: list[Path] = []
        self._lock = None
        self._lock_path: Path | None = None

    def _error(self, exc: OSError, doing: str) -> ConfigError:
        hint = f"{doing}: {exc.strerror or exc}"
        return ConfigError(self.field, self._text, self._writable, hint)

    def _make_dirs(self, directory: Path) -> None:
        missing = []
        probe = directory
        while not probe.exists():
            missing.append(probe)
            probe = probe.parent
        for folder in reversed(missing):
            try:
                folder.mkdir()
            except FileExistsError:
                continue  # made meanwhile by someone else: not ours to remove
            except OSError as exc:
                self._rollback()
                raise self._error(exc, f"cannot create {folder}") from None
            self._created.append(folder)

    def _acquire(self, lock_path: Path, what: str) -> None:
        """Take the lock at once or raise a ConfigError (the caller rolls back)."""
        from filelock import FileLock, Timeout

        lock = FileLock(lock_path, timeout=0)
        try:
            lock.acquire()
        except Timeout:
            if not lock_path.exists():  # not held by anyone: it could not be created
                hint = f"cannot create {lock_path}"
                raise ConfigError(self.field, self._text, self._writable, hint) from None
            raise ConfigError(
                self.field,
                self._text,
                f"a {what} no other formationlab process is writing",
                f"another one holds {lock_path}: wait for it to finish or choose another path",
            ) from None
        except OSError as exc:
            raise self._error(exc, f"cannot write {lock_path.parent}") from None
        self._lock, self._lock_path = lock, lock_path

    def _release(self) -> None:
        if self._lock is None:
            return
        # unlinked while still held: a newcomer creates a fresh lock file (filelock checks that
        # the file it locked is still linked), and no folder is left with a stray lock file
        with contextlib.suppress(OSError):
            os.unlink(self._lock_path)
        self._lock.release()
        self._lock = None

    def _rollback(self) -> None:
        self._release()
        for folder in reversed(self._created):
            with contextlib.suppress(OSError):
                folder.rmdir()  # only if empty: never a file someone else put there
        self._created = []


class RunDir(_Transaction):
    """An output folder written as one transaction (see the module docstring).

    Use it as a context manager: ``with RunDir(d) as out:`` checks, creates and locks ``d``
    and returns the transaction; write files into ``out.path`` (the staging folder); leaving
    the block commits, an exception rolls back. Errors writing into the folder become a
    :class:`ConfigError` naming it.

    Parameters
    ----------
    target : path-like
        The output folder.
    field : str, default "directory"
        Names the path in error messages (``"--out"`` on the command line).
    replaces : iterable of str, default :data:`OUTPUT_FILES`
        Files of ``target`` that this transaction owns: those it does not write are removed on
        commit.

    Examples
    --------
    A second run into the same folder replaces the first one's files, and removes those of
    :data:`OUTPUT_FILES` it did not write; an exception leaves the folder as it was:

    >>> import tempfile
    >>> tmp = tempfile.TemporaryDirectory()
    >>> run = Path(tmp.name) / "run"
    >>> with RunDir(run) as out:
    ...     _ = (out.path / "metrics.json").write_text("{}")
    ...     _ = (out.path / "report.html").write_text("<html></html>")
    >>> with RunDir(run) as out:
    ...     _ = (out.path / "metrics.json").write_text('{"team": {}}')
    >>> sorted(p.name for p in run.iterdir()), (run / "metrics.json").read_text()
    (['metrics.json'], '{"team": {}}')
    >>> try:
    ...     with RunDir(run) as out:
    ...         _ = (out.path / "metrics.json").write_text("half-written")
    ...         raise KeyboardInterrupt
    ... except KeyboardInterrupt:
    ...     pass
    >>> (run / "metrics.json").read_text()
    '{"team": {}}'
    >>> tmp.cleanup()
    """

    def __init__(
        self,
        target: str | os.PathLike[str],
        *,
        field: str = "directory",
        replaces: Iterable[str] = OUTPUT_FILES,
    ):
        self.target = check_path(target, field)
        super().__init__(field, str(os.fspath(target)), "directory")
        self.replaces = frozenset(replaces)
        self._staging: Path | None = None

    @property
    def path(self) -> Path:
        """The staging folder to write into (inside the target)."""
        if self._staging is None:
            raise RuntimeError("RunDir.path is only available inside its `with` block")
        return self._staging

    def open(self) -> Path:
        """Create the target, make the staging folder (which proves it writable), lock it and
        remove what killed runs left; return the staging folder."""
        self._make_dirs(self.target)
        try:
            self._staging = Path(tempfile.mkdtemp(prefix=STAGING_PREFIX, dir=self.target))
        except OSError as exc:
            self._rollback()
            raise self._error(exc, f"cannot write {self.target}") from None
        try:
            self._acquire(self.target / LOCK_FILE, "directory")
            _remove_leftovers(self.target, keep=self._staging)
        except BaseException as exc:
            self.abort()
            if isinstance(exc, OSError):
                raise self._error(exc, f"cannot write {self.target}") from None
            raise
        return self._staging

    def commit(self) -> Path:
        """Swap the staged files in, remove stale ones, unlock; return the target."""
        staging = self.path
        try:
            staged = sorted(p.name for p in staging.iterdir())
            for name in staged:
                if (self.target / name).is_dir() and not (self.target / name).is_symlink():
                    raise IsADirectoryError(21, "a folder of that name is in the way", name)
            for name in staged:
                os.replace(staging / name, self.target / name)
            for name in sorted(self.replaces - set(staged)):
                stale = self.target / name
                if stale.is_file() or stale.is_symlink():
                    stale.unlink()
        except OSError as exc:
            self.abort()
            raise self._error(exc, f"cannot write {self.target}") from None
        shutil.rmtree(staging, ignore_errors=True)
        self._staging = None
        self._created = []  # it holds our files now: keep it
        self._release()
        return self.target

    def abort(self) -> None:
        """Remove the staging folder, unlock, and remove the folders this transaction made."""
        if self._staging is not None:
            shutil.rmtree(self._staging, ignore_errors=True)
            self._staging = None
        self._rollback()

    def __enter__(self) -> RunDir:
        self.open()
        return self

    def __exit__(
        self,
        kind: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        if exc is None:
            self.commit()
            return
        self.abort()
        if isinstance(exc, OSError) and _inside(exc.filename, self.target):
            name = Path(exc.filename).name
            raise self._error(exc, f"cannot write {name} into {self.target}") from None


class OutputFile(_Transaction):
    """One output file written as a transaction (``tune --out``).

    ``with OutputFile(p) as out:`` checks ``p``'s folder (created if needed) and locks
    ``.NAME.formationlab.lock`` beside it; write to ``out.path`` (a temporary file beside
    ``p``), which replaces ``p`` when the block succeeds. On failure nothing is left.

    Examples
    --------
    >>> import tempfile
    >>> tmp = tempfile.TemporaryDirectory()
    >>> target = Path(tmp.name) / "tuned.yaml"
    >>> with OutputFile(target, field="--out") as out:
    ...     _ = out.path.write_text("law: {kg: 2.0}")
    >>> target.read_text(), sorted(p.name for p in target.parent.iterdir())
    ('law: {kg: 2.0}', ['tuned.yaml'])
    >>> tmp.cleanup()
    """

    def __init__(self, target: str | os.PathLike[str], *, field: str = "path"):
        self.target = check_path(target, field, kind="file")
        super().__init__(field, str(os.fspath(target)), "file")
        self._temp: Path | None = None

    @property
    def path(self) -> Path:
        """The temporary file to write (beside the target)."""
        if self._temp is None:
            raise RuntimeError("OutputFile.path is only available inside its `with` block")
        return self._temp

    def __enter__(self) -> OutputFile:
        folder = self.target.parent
        self._make_dirs(folder)
        temp = _temp_name(self.target)
        try:
            temp.touch(exist_ok=False)  # proves the folder writable
        except OSError as exc:
            self._rollback()
            raise self._error(exc, f"cannot write {folder}") from None
        self._temp = temp
        try:
            self._acquire(folder / f".{self.target.name}.formationlab.lock", "file")
            for old in folder.glob(f".{glob.escape(self.target.name)}{_TEMP_MARK}-*"):
                if old != temp:
                    old.unlink(missing_ok=True)  # left by a killed run
        except BaseException as exc:
            self._discard(temp)
            self._temp = None
            if isinstance(exc, OSError):
                raise self._error(exc, f"cannot write {folder}") from None
            raise
        return self

    def __exit__(
        self,
        kind: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        temp, self._temp = self._temp, None
        if exc is None:
            try:
                os.replace(temp, self.target)
            except OSError as error:
                self._discard(temp)
                raise self._error(error, f"cannot write {self.target}") from None
            self._created = []
            self._release()
            return
        self._discard(temp)
        if isinstance(exc, OSError) and _inside(exc.filename, self.target.parent):
            raise self._error(exc, f"cannot write {self.target}") from None

    def _discard(self, temp: Path | None) -> None:
        if temp is not None:
            with contextlib.suppress(OSError):
                temp.unlink()
        self._rollback()


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike[str]) -> Iterator[Path]:
    """A temporary path beside ``path`` (same suffix) that replaces ``path`` if the block
    succeeds, and is removed if it fails: a killed or failed writer leaves no half file.

    Examples
    --------
    >>> import tempfile
    >>> target = Path(tempfile.mkdtemp()) / "a.txt"
    >>> with atomic_path(target) as tmp:
    ...     _ = tmp.write_text("done")
    >>> target.read_text(), sorted(p.name for p in target.parent.iterdir())
    ('done', ['a.txt'])
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    temp = _temp_name(path)
    try:
        yield temp
        os.replace(temp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            temp.unlink()
        raise


def _temp_name(path: Path) -> Path:
    return path.with_name(f".{path.name}{_TEMP_MARK}-{secrets.token_hex(4)}{path.suffix}")


def _inside(filename: object, folder: Path) -> bool:
    if not isinstance(filename, str | os.PathLike):
        return False
    try:
        Path(os.path.abspath(filename)).relative_to(folder)
    except ValueError:
        return False
    return True


# a staging folder of formationlab < 0.2, made beside the target by tempfile.mkdtemp
_OLD_STAGING = r"\.{name}\.[a-z0-9_]{{8}}\.tmp"


def _remove_leftovers(target: Path, keep: Path) -> None:
    """Staging folders and temporary files of killed runs (the caller holds the lock)."""
    for entry in target.iterdir():
        name = entry.name
        if entry == keep:
            continue
        if name.startswith(STAGING_PREFIX) and entry.is_dir() and not entry.is_symlink():
            shutil.rmtree(entry, ignore_errors=True)
        elif (
            name.startswith(".")
            and entry.is_file()
            and any(name.startswith(f".{own}{_TEMP_MARK}") for own in OUTPUT_FILES)
        ):
            entry.unlink(missing_ok=True)
    # best effort: the parent may not be writable, and only formationlab's files are removed
    pattern = re.compile(_OLD_STAGING.format(name=re.escape(target.name)))
    with contextlib.suppress(OSError):
        for entry in target.parent.iterdir():
            if (
                pattern.fullmatch(entry.name)
                and entry.is_dir()
                and not entry.is_symlink()
                and all(p.name in OUTPUT_FILES for p in entry.iterdir())
            ):
                shutil.rmtree(entry, ignore_errors=True)
