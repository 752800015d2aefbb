"""Writing files so that nothing is lost and nothing is overwritten by accident.

Every output OUT of a script is checked before any work (`check_new_output`), held under a lock
while it is written (`output_lock`: OUT.lock, holding the writer's pid), and written under a
temporary name renamed into place only when complete (`atomic_output`: OUT.partial). A write that
fails for lack of space, a file-size limit or a read-only disk is one line naming OUT and the fix,
and leaves no .partial behind.
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import hashlib
import os
import re
import resource
import signal
import threading
from collections.abc import Iterable, Iterator
from pathlib import Path

from iris_common.hdf5 import DatasetError

# errno values that mean "this disk cannot take the output", with what to do about each.
_DISK_FIXES = {
    errno.ENOSPC: "free disk space, or write --out to another disk",
    errno.EDQUOT: "free space within your quota, or write --out to another disk",
    errno.EFBIG: "raise the file-size limit (ulimit -f), or write --out where the limit allows it",
    errno.EROFS: "write --out to a writable file system",
    errno.EACCES: "write --out to a directory you may write to",
    errno.EPERM: "write --out to a directory you may write to",
}


def _error(path: str | os.PathLike, problem: str, fix: str) -> ValueError:
    # DatasetError: the project's one "file: problem; fix" error, which the scripts report as `error: ...`
    return DatasetError(path, problem, fix)


def partial_path(path: str | os.PathLike) -> Path:
    path = Path(path)
    return path.with_name(path.name + ".partial")


def lock_path(path: str | os.PathLike) -> Path:
    path = Path(path)
    return path.with_name(path.name + ".lock")


def check_new_output(out: str | os.PathLike, inputs: Iterable[str | os.PathLike] = (), directory: bool = False) -> Path:
    """Refuse, before any work, an --out that would overwrite what it must not.

    A file output must not exist yet (outputs are never overwritten) and must not be an input. A
    directory output (`directory=True`: a run directory, which a rerun resumes) may exist, but
    only as a directory."""
    out = Path(out)
    for src in inputs:
        if out.exists() and Path(src).exists() and os.path.samefile(out, src):
            raise _error(out, "is also an input of this command", "pass a new --out; inputs are never modified in place")
    if directory:
        if out.exists() and not out.is_dir():
            raise _error(out, "is a file, and --out names a run directory here", "pass a directory path for --out")
        return out
    if out.is_dir():
        raise _error(out, "is a directory, and --out names the output file", f"pass a file path, e.g. --out {out / 'out.hdf5'}")
    if out.exists() or out.is_symlink():
        raise _error(out, "already exists", "delete it first or choose another --out; an output is never overwritten")
    return out


@contextlib.contextmanager
def output_lock(out: str | os.PathLike) -> Iterator[Path]:
    """Hold OUT.lock while writing OUT (a file, or a run directory), so that a second run with the
    same --out stops at once, naming the holder's pid, instead of both writing one .partial or .parts.

    The lock is an flock on that file, which the kernel drops when its process ends, even by
    kill -9: a lock file left behind by a dead run is simply taken over, never a reason to refuse."""
    out = Path(out)
    lock = lock_path(out)
    _write_errors_not_signals()  # here too: worker processes started while the lock is held inherit it
    try:
        lock.parent.mkdir(parents=True, exist_ok=True)
        while True:
            fd = os.open(lock, os.O_RDWR | os.O_CREAT, 0o644)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                holder = os.pread(fd, 32, 0).decode(errors="replace").strip() or "unknown"
                os.close(fd)
                raise _error(out, f"is being written by another run (pid {holder}, lock {lock})",
                             "wait for that run to end or stop it; two runs must not write one --out") from None
            # A run finishing between our open and our flock unlinks the file we opened: lock the
            # file now at the path, or two runs would each hold a lock on a different file.
            try:
                if os.stat(lock).st_ino == os.fstat(fd).st_ino:
                    break
            except FileNotFoundError:
                pass
            os.close(fd)
        os.ftruncate(fd, 0)
        os.write(fd, f"{os.getpid()}\n".encode())
    except OSError as e:
        raise _disk_error(out, e) or e from None
    try:
        yield lock
    finally:
        lock.unlink(missing_ok=True)  # before the flock goes, so nobody takes a lock on a file about to vanish
        os.close(fd)


def _disk_error(path: Path, e: BaseException) -> ValueError | None:
    """The one-line error for a write the disk refused (full, over a size limit, read-only), or None."""
    code = e.errno if isinstance(e, OSError) else None
    if code is None:  # h5py and torch put the C library's errno in their messages, if anywhere
        m = re.search(r"errno = (\d+)", str(e))
        code = int(m[1]) if m else None
    if code in _DISK_FIXES:
        return _error(path, f"could not be written: {os.strerror(code)}", _DISK_FIXES[code])
    if isinstance(e, RuntimeError) and "PytorchStreamWriter failed" in str(e):  # torch.save, which gives no errno
        return _error(path, "could not be written (the write failed: is the disk full or the file-size limit reached?)",
                      "free disk space or raise the file-size limit (ulimit -f), then rerun")
    return None


def _write_errors_not_signals() -> None:
    """A write past the file-size limit (ulimit -f) raises SIGXFSZ, whose default action kills the
    process with a core dump; ignored, the write fails with EFBIG, which becomes a clear error.
    Only the main thread may set a signal's handler."""
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)


def check_room(path: Path, size: int) -> None:
    """Refuse to start writing about `size` bytes at `path` where the file-size limit (ulimit -f) or
    the free space will not take them: HDF5 does not raise on a write the disk refuses, it crashes
    the process (seen: a segfault), so that must not happen mid-file."""
    limit = resource.getrlimit(resource.RLIMIT_FSIZE)[0]
    if limit != resource.RLIM_INFINITY and size > limit:
        raise _error(path, f"would be about {_mb(size)}, over the file-size limit of {_mb(limit)}", _DISK_FIXES[errno.EFBIG])
    disk = os.statvfs(path.parent)
    free = disk.f_bavail * disk.f_frsize
    if size > free:
        raise _error(path, f"needs about {_mb(size)}, and its disk has {_mb(free)} free", _DISK_FIXES[errno.ENOSPC])


def _mb(size: int) -> str:
    return f"{size / 1e6:.1f} MB"


@contextlib.contextmanager
def atomic_output(path: str | os.PathLike, partial: str | os.PathLike | None = None, size: int | None = None) -> Iterator[Path]:
    """Yield a temporary path beside `path` (`partial`, default PATH.partial); rename it to `path` if
    the block finishes, else delete it. A write the disk refuses becomes a one-line error naming
    `path` and the fix; with `size` (an upper bound of the bytes the block writes), so does one it
    would refuse, before anything is written (check_room)."""
    path = Path(path)
    tmp = Path(partial) if partial is not None else partial_path(path)
    _write_errors_not_signals()
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        if tmp.exists():
            tmp.unlink()
        if size is not None:
            check_room(path, size)
        yield tmp
        os.replace(tmp, path)
    except BaseException as e:
        with contextlib.suppress(OSError):
            tmp.unlink(missing_ok=True)
        disk = _disk_error(path, e)
        if disk is not None:
            raise disk from None
        raise


def file_sha256(path: str | os.PathLike) -> str:
    """The file's sha256, hex: what a dataset records of the landmark encoder that made its codes."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()
