"""Atomic file writes for the JSON files of contact sequences and feasibility models: a temporary file
in the target folder, flushed to disk, then renamed into place (a reader never sees half a file)."""
import json
import os
import tempfile


def _default_mode():
    umask = os.umask(0)
    os.umask(umask)
    return 0o666 & ~umask


def atomic_write(path, write, binary=False, error=OSError, what="file"):
    """Calls write(f) on a temporary file beside `path`, then renames it to `path`. Permissions are the
    usual ones (0666 minus the umask, not mkstemp's 0600). OSError → `error` naming the path."""
    path = os.fspath(path)
    folder = os.path.dirname(os.path.abspath(path))
    tmp = None
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{os.path.basename(path)}.", suffix=".tmp", dir=folder)
        with os.fdopen(fd, "wb" if binary else "w") as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
        os.chmod(tmp, _default_mode())
        os.replace(tmp, path)
        tmp = None
    except OSError as e:
        raise error(f"can't write the {what} to '{path}': {e.strerror or e}") from e
    finally:
        if tmp is not None and os.path.exists(tmp):
            os.unlink(tmp)
    return path


def atomic_write_json(path, obj, error=OSError, what="file"):
    return atomic_write(path, lambda f: json.dump(obj, f, indent=1, allow_nan=False), error=error, what=what)
