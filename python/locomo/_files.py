"""Atomic file writes (results, HTML views, plots, contact sequences, feasibility models): a temporary
file in the target folder, flushed to disk, then renamed into place (a reader never sees half a file)."""
import json
import os
import tempfile


def _default_mode():
    umask = os.umask(0)
    os.umask(umask)
    return 0o666 & ~umask


def write_temporary(path, write, binary=False):
    """Calls write(f) on a new temporary file beside `path`, flushed to disk, with the usual permissions
    (0666 minus the umask, not mkstemp's 0600); returns its name, for os.replace(name, path). OSError
    propagates, the temporary file removed."""
    path = os.fspath(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{os.path.basename(path)}.", suffix=".tmp",
                               dir=os.path.dirname(os.path.abspath(path)))
    try:
        with os.fdopen(fd, "wb") if binary else os.fdopen(fd, "w", encoding="utf-8") as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
        os.chmod(tmp, _default_mode())
    except BaseException:
        os.unlink(tmp)
        raise
    return tmp


def atomic_write(path, write, binary=False, error=OSError, what="file"):
    """Calls write(f) on a temporary file beside `path`, then renames it to `path`. OSError → `error`
    naming the path."""
    path = os.fspath(path)
    try:
        tmp = write_temporary(path, write, binary)
        try:
            os.replace(tmp, path)
        except BaseException:
            os.unlink(tmp)
            raise
    except OSError as e:
        raise error(f"can't write the {what} to '{path}': {e.strerror or e}") from e
    return path


def atomic_write_json(path, obj, error=OSError, what="file"):
    return atomic_write(path, lambda f: json.dump(obj, f, indent=1, allow_nan=False), error=error, what=what)
