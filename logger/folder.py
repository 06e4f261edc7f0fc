"""One run's output folder: owned by one run at a time, never a mix of two runs.

The contract (``docs/reliability.md``, "The output folder"):

1. **Claim.** :class:`OutputFolder` creates the folder if needed and takes an exclusive
   lock on it (``flock`` on ``.objecttracker.lock`` inside it, a file opened for
   writing, as NFS's emulation of ``flock`` needs; the kernel drops the lock when the
   process dies, SIGKILL included, so a lock is never stale, and the file is removed
   when the run releases the folder).  A second run into the same
   folder is refused at once with a :class:`~objecttracker.core.errors.UserError`, and nothing in
   the folder is touched.  The claim also checks, without changing anything, that
   every output file can be written (``results.txt`` that is a folder, a read-only file
   system: one line before the first frame).
2. **Begin.** :meth:`OutputFolder.begin` replaces an earlier run's ``summary.yml`` with
   one saying ``end_reason: incomplete``, then removes that run's ``results.txt``,
   frame files and leftovers (``results.txt.part``, ``*.tmp``).  From this moment until
   the run's own summary replaces the marker, the folder says that its run has not
   finished; after a crash or SIGKILL it keeps saying so, and the next run cleans it.
3. **Publish.** :class:`~objecttracker.logger.writers.RunWriter` writes the frame files as it goes,
   gathers ``results.txt`` in ``results.txt.part`` and renames it at the end; the final
   ``summary.yml`` is written last.

A claim that never began (bad input found after the claim) removes the folders it
created, so bad input leaves nothing behind.
"""

from __future__ import annotations

import fcntl
import os
import tempfile
import time
from itertools import chain
from pathlib import Path
from typing import Any, Mapping

import yaml

from objecttracker.core.errors import UserError, printable
from objecttracker.logger.yamltext import block_yaml

RESULTS, SUMMARY, FRAMES, LOCK = "results.txt", "summary.yml", "frames", ".objecttracker.lock"
RESULTS_PART = RESULTS + ".part"
FRAME_FILES = "[0-9]" * 6 + ".yml"
#: What the GUI adds to a run's folder: the recorded Output view and its snapshots.
RECORDING, SNAPSHOTS = "annotated.mp4", "snapshots"
SNAPSHOT_FILES = "frame_" + "[0-9]" * 6 + ".png"
INCOMPLETE = "incomplete"  # end_reason of a run that has not finished (or was killed)


def _utf8(text: str) -> bytes:
    """``text`` as UTF-8 bytes, :func:`printable` when it holds what UTF-8 cannot."""
    try:
        return text.encode("utf-8")
    except UnicodeEncodeError:
        return printable(text).encode("utf-8")


def write_atomic(path: Path, data: str | bytes) -> None:
    """Write ``data`` (text as UTF-8, or bytes) to ``path`` so that readers see the old
    file or the whole new one.  Text is :func:`printable` first: a run over a path that
    is not UTF-8 still writes its files."""
    tmp = path.with_name(f".{path.name}.tmp")
    payload = data if isinstance(data, bytes) else _utf8(data)
    try:
        with open(tmp, "wb") as handle:
            handle.write(payload)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


#: PyYAML's libyaml emitter when the installed PyYAML has it (the same text as the
#: pure-Python one, about 5x faster on frame records: ``python -m bench.writer``), else
#: the latter.
SAFE_DUMPER = getattr(yaml, "CSafeDumper", yaml.SafeDumper)


class _Dumper(SAFE_DUMPER):  # type: ignore[misc, valid-type]
    """:data:`SAFE_DUMPER` whose strings are :func:`printable`: libyaml cannot encode a
    path that is not UTF-8 (``UnicodeEncodeError`` after the whole run), and the
    pure-Python emitter would write it as ``"\\uDCFF"``, which reads back as that
    surrogate.  Every other string is represented as by :data:`SAFE_DUMPER`."""

    def ignore_aliases(self, data: Any) -> bool:
        return True  # no anchors: a reader of our files refuses aliases (alias bombs)


def _represent_str(dumper: yaml.representer.SafeRepresenter, data: str) -> yaml.Node:
    return dumper.represent_str(data if data.isascii() else printable(data))


_Dumper.add_representer(str, _represent_str)


def dump_yaml(record: Mapping[str, Any]) -> str:
    """``record`` as safe YAML text, keys in their given order: PyYAML's text, written
    directly for the plain values frame records hold (:mod:`objecttracker.logger.yamltext`,
    several times faster than PyYAML with libyaml: ``python -m bench.writer``), by PyYAML
    for anything else.  The one place YAML text is made: a string that is not UTF-8 (a
    path's undecodable bytes) is written with backslash escapes (:func:`printable`)."""
    record = dict(record)
    return block_yaml(record) or yaml.dump(record, Dumper=_Dumper, sort_keys=False)


def write_yaml(path: Path, record: Mapping[str, Any]) -> None:
    """``record`` as YAML, atomically, keys in their given order."""
    write_atomic(path, dump_yaml(record))


def _missing_parents(path: Path) -> list[Path]:
    """``path`` and those of its parents that do not exist yet, innermost first."""
    missing = []
    while not path.exists() and not path.is_symlink() and path != path.parent:
        missing.append(path)
        path = path.parent
    return missing


class OutputFolder:
    """A run's exclusive claim on its output folder (see the module docstring).

    ``frame_files``: the run writes ``frames/`` (so ``frames`` must be a folder).
    Release with :meth:`release` (or leave a ``with`` block); a
    :class:`~objecttracker.logger.writers.RunWriter` given the folder releases it when it closes.
    """

    def __init__(self, path: str | Path, frame_files: bool = True) -> None:
        self.path = Path(path)
        self.frame_files = frame_files
        self.begun = False
        created = _missing_parents(self.path)
        self._fd: int | None = None
        self._created = created
        try:
            self.path.mkdir(parents=True, exist_ok=True)
        except (OSError, ValueError) as exc:  # ValueError: a NUL byte in the path
            raise UserError(f"cannot write output folder {self.path}: "
                            f"{getattr(exc, 'strerror', None) or exc}") from None
        try:
            self._fd = self._lock(self.path / LOCK)
            self._preflight()
        except BaseException:
            self.release()
            raise

    def _lock(self, lock: Path) -> int:
        """The descriptor of ``lock``, exclusively ``flock``-ed; tried again when the
        file was replaced between opening and locking it (a run releasing the folder)."""
        while True:
            try:
                fd = os.open(lock, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o644)
            except OSError as exc:
                raise UserError(f"cannot write output folder {self.path}: "
                                f"{exc.strerror or exc}") from None
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                same = os.fstat(fd).st_ino == os.stat(lock).st_ino
            except BlockingIOError:
                os.close(fd)
                raise UserError(f"output folder {self.path} is in use by another "
                                "objecttracker run; wait for it or choose another "
                                "--output") from None
            except FileNotFoundError:
                same = False
            except OSError as exc:
                os.close(fd)
                raise UserError(f"cannot lock output folder {self.path}: "
                                f"{exc.strerror or exc}") from None
            if same:
                return fd
            os.close(fd)

    def _preflight(self) -> None:
        """Refuse, before anything changes, a folder the run could not write."""
        wanted = [(RESULTS, False), (RESULTS_PART, False), (SUMMARY, False)]
        if self.frame_files:
            wanted.append((FRAMES, True))
        for name in (FRAMES, SNAPSHOTS):  # folders whose files begin() clears
            if (self.path / name).is_symlink():
                raise UserError(f"cannot write output in {self.path}: {name} is a symlink "
                                "(a run clears and writes only a folder of its own)")
        for name, is_dir in wanted:
            target = self.path / name
            if (target.exists() or target.is_symlink()) and target.is_dir() != is_dir:
                kind = "not a folder" if is_dir else "a folder"
                raise UserError(f"cannot write output in {self.path}: {name} is {kind}")
        try:
            with tempfile.TemporaryFile(dir=self.path):
                pass  # O_TMPFILE where supported: nothing visible is created
        except OSError as exc:
            raise UserError(f"cannot write output folder {self.path}: "
                            f"{exc.strerror or exc}") from None

    def begin(self) -> None:
        """Mark the folder incomplete and clear an earlier run's output (step 2)."""
        try:
            write_yaml(self.path / SUMMARY, {
                "end_reason": INCOMPLETE, "pid": os.getpid(),
                "started": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
                "note": "this run has not finished, or was killed; run again to replace it"})
            self.begun = True
            for name in (RESULTS, RESULTS_PART, RECORDING):
                (self.path / name).unlink(missing_ok=True)
            snapshots = self.path / SNAPSHOTS
            if snapshots.is_dir():  # an earlier run's: they are not of this one
                for old in snapshots.glob(SNAPSHOT_FILES):
                    old.unlink()
                if not any(snapshots.iterdir()):
                    snapshots.rmdir()  # made again by the first snapshot of this run
            frames = self.path / FRAMES
            leftovers = chain(self.path.glob(".*.tmp"), frames.glob(FRAME_FILES),
                              frames.glob(".*.tmp")) if frames.is_dir() \
                else self.path.glob(".*.tmp")
            for stale in leftovers:
                stale.unlink()
            if self.frame_files:
                frames.mkdir(exist_ok=True)
        except OSError as exc:
            raise UserError(f"cannot write output in {self.path}: "
                            f"{exc.strerror or exc}") from None

    def _close_fd(self) -> None:
        if self._fd is not None:
            os.close(self._fd)  # closing the descriptor drops the flock
            self._fd = None

    def release(self) -> None:
        """Drop the lock (its file removed first, while still held); a claim that never
        began removes the folders it created."""
        if self._fd is not None:
            (self.path / LOCK).unlink(missing_ok=True)
            self._close_fd()
        if not self.begun:
            for folder in self._created:
                try:
                    folder.rmdir()
                except OSError:
                    break  # not empty (someone else's files): leave it

    def __enter__(self) -> OutputFolder:
        return self

    def __exit__(self, *exc: object) -> None:
        self.release()
