"""Results files: one `.npz` (arrays) and one `.json` (summary) per run, written atomically.

Every command that writes results (`locomo solve`, and the commands built on it) goes through `save`;
every command that reads them (`view`, `plot`, `simulate`) goes through `load`. A write goes to
temporary files in the target folder, then both are renamed into place: a failed or interrupted run
never leaves a truncated npz, nor an npz and a JSON from different runs (the JSON, renamed last, names
the npz's run id).
"""
import json
import os
import uuid

import numpy as np

from ._files import write_temporary


class ResultsError(ValueError):
    """A results file that can't be read or written: missing, foreign, truncated, unwritable."""


def _ragged_to_padded(name, value):
    """Per-node vectors or matrices of different leading sizes (contact forces, controls and feedback
    gains of a problem with impulse nodes) are stored NaN-padded in one array plus their leading sizes,
    so the file loads without pickle. Their other dimensions must agree."""
    items = [np.atleast_1d(np.asarray(v, dtype=float)) for v in value]
    tails = {a.shape[1:] for a in items if a.shape[0] > 0}
    if len(tails) > 1:
        raise ValueError(f"results array '{name}': entries of shapes {sorted(tails)} can't be stored together")
    tail = tails.pop() if tails else ()
    width = max((a.shape[0] for a in items), default=0)
    padded = np.full((len(items), width) + tail, np.nan)
    for i, a in enumerate(items):
        if a.shape[0]:
            padded[i, :a.shape[0]] = a
    return {name: padded, f"{name}__lengths": np.array([a.shape[0] for a in items], dtype=np.int64)}


def _plain_arrays(arrays):
    out = {}
    for name, value in arrays.items():
        if isinstance(value, np.ndarray) and value.dtype != object:
            out[name] = value
            continue
        if isinstance(value, (list, tuple, np.ndarray)):
            try:
                a = np.asarray(value, dtype=float)
                if a.dtype != object:
                    out[name] = a
                    continue
            except ValueError:
                pass
            out.update(_ragged_to_padded(name, value))
            continue
        out[name] = np.asarray(value)
    return out


def save(directory, name, arrays, summary):
    """Writes DIRECTORY/NAME.npz and DIRECTORY/NAME.json atomically (temporary files + rename).

    arrays: name → array (lists of vectors of different lengths are allowed); summary: JSON-serializable.
    Raises ResultsError if the folder can't be created or written."""
    try:
        os.makedirs(directory, exist_ok=True)
    except (OSError, ValueError) as e:
        raise ResultsError(f"--out '{directory}' can't be used as a folder: {e.strerror or e}") from e
    if not os.path.isdir(directory):
        raise ResultsError(f"--out '{directory}' is not a folder")
    run_id = uuid.uuid4().hex
    plain = _plain_arrays(arrays)
    plain["run_id"] = np.array(run_id)
    summary = dict(summary, run_id=run_id, arrays=sorted(plain))
    npz_path = os.path.join(directory, f"{name}.npz")
    json_path = os.path.join(directory, f"{name}.json")
    temporary = []
    try:  # both files written before either is renamed into place
        temporary.append(write_temporary(npz_path, lambda f: np.savez(f, **plain), binary=True))
        temporary.append(write_temporary(json_path, lambda f: json.dump(summary, f, indent=2, allow_nan=True)))
        os.replace(temporary[0], npz_path)
        os.replace(temporary[1], json_path)
        temporary.clear()
    except OSError as e:
        raise ResultsError(f"can't write results to '{directory}': {e.strerror or e}") from e
    finally:
        for tmp in temporary:
            if os.path.exists(tmp):
                os.unlink(tmp)
    return npz_path, json_path


def load(path):
    """Reads a results file (NAME.npz, NAME.json or NAME) → (arrays, summary).

    Ragged arrays come back as lists of per-node arrays. Raises ResultsError for a missing, truncated or
    foreign file, or an npz and a JSON from different runs."""
    base = str(path)
    for ext in (".npz", ".json"):
        if base.endswith(ext):
            base = base[: -len(ext)]
    npz_path, json_path = base + ".npz", base + ".json"
    if not os.path.isfile(npz_path):
        raise ResultsError(f"results file '{npz_path}' not found")
    try:
        with np.load(npz_path, allow_pickle=False) as f:
            raw = {k: f[k] for k in f.files}
    except Exception as e:  # zipfile.BadZipFile, ValueError (pickled arrays), OSError …
        raise ResultsError(f"'{npz_path}' is not a locomo results file ({type(e).__name__}: {e})") from e
    if "xs" not in raw or "run_id" not in raw:
        raise ResultsError(f"'{npz_path}' is not a locomo results file (no xs or run_id)")
    summary = {}
    if os.path.isfile(json_path):
        try:
            with open(json_path) as f:
                summary = json.load(f)
        except (OSError, ValueError) as e:
            raise ResultsError(f"'{json_path}' can't be read: {e}") from e
        if summary.get("run_id") != str(raw["run_id"]):
            raise ResultsError(f"'{npz_path}' and '{json_path}' come from different runs")
    arrays = {}
    for k, v in raw.items():
        if k.endswith("__lengths"):
            continue
        lengths = raw.get(f"{k}__lengths")
        arrays[k] = [v[i, :n] for i, n in enumerate(lengths)] if lengths is not None else v
    arrays["run_id"] = str(raw["run_id"])
    return arrays, summary
