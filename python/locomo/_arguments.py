"""Clear errors for wrong argument types at the C++ boundary.

nanobind rejects an argument of the wrong type with a generic four-line TypeError listing every
signature. Every function and method of locomo._core is wrapped here: lists and tuples of numbers (and
integer arrays) are accepted where a float array is expected, and any other mismatch raises a TypeError
that names the argument, the expected type and shape, and what was passed. The wrapper costs one
Python call per call and does nothing else unless nanobind refused the arguments.
"""
import functools
import re

import numpy as np

_INCOMPATIBLE = "incompatible function arguments"


def _top_level(text, char):
    """Indices of `char` in text outside brackets and parentheses."""
    depth = 0
    for i, ch in enumerate(text):
        if ch in "[(":
            depth += 1
        elif ch in "])":
            depth -= 1
        elif ch == char and depth == 0:
            yield i


def _split_top_level(text):
    cuts = [-1] + list(_top_level(text, ",")) + [len(text)]
    parts = [text[a + 1:b].strip() for a, b in zip(cuts, cuts[1:])]
    return [p for p in parts if p]


def _strip_default(text):
    """(text without a top-level ' = default', whether there was one)."""
    i = next(_top_level(text, "="), None)
    return (text.strip(), False) if i is None else (text[:i].strip(), True)


def _parameters(signature):
    """[(name, type or None, has_default)] from a nanobind signature 'def f(a: T, b: U = \\0) -> R'."""
    m = re.match(r"def [^(]*\((.*)\)(?: -> .*)?$", signature, re.S)
    if not m:
        return None
    params = []
    for p in _split_top_level(m.group(1)):
        if p in ("/", "*") or p.startswith("*"):
            continue
        name, _, rest = p.partition(":")
        annotation, has_default = _strip_default(rest if rest else name)
        if not rest:
            name, annotation = annotation, None
        params.append((name.strip(), annotation.strip() if annotation else None, has_default))
    return params


def _signatures(fn):
    try:
        return [s[0] for s in fn.__nb_signature__]
    except (AttributeError, TypeError, IndexError):
        return []


def _is_array_type(annotation):
    return annotation is not None and annotation.startswith("numpy.ndarray[dtype=float64")


def _is_array_list_type(annotation):
    return annotation is not None and re.match(r"(collections\.abc\.Sequence|list)\[numpy\.ndarray", annotation)


def _to_array(value):
    """value as a float array when it is a list/tuple of numbers or an integer/bool array, else None."""
    if isinstance(value, np.ndarray) and value.dtype == np.float64:
        return None
    if isinstance(value, (list, tuple, np.ndarray)) and not isinstance(value, str):
        try:
            a = np.asarray(value, dtype=np.float64)
        except (TypeError, ValueError):
            return None
        return a if a.dtype == np.float64 and a.dtype != object else None
    return None


def _bind(params, args, kwargs):
    """{name: value} for one signature, or None when the call does not fit its arity."""
    if len(args) > len(params):
        return None
    bound = {params[i][0]: a for i, a in enumerate(args)}
    for k, v in kwargs.items():
        if k in bound or k not in {p[0] for p in params}:
            return None
        bound[k] = v
    return bound


def _coerced(fn, args, kwargs):
    """(args, kwargs) with lists of numbers turned into float arrays where arrays are expected."""
    for signature in _signatures(fn):
        params = _parameters(signature)
        if params is None or _bind(params, args, kwargs) is None:
            continue
        changed = False
        new_args, new_kwargs = list(args), dict(kwargs)
        for i, (name, annotation, _) in enumerate(params):
            if i < len(args):
                value, put = args[i], functools.partial(new_args.__setitem__, i)
            elif name in kwargs:
                value, put = kwargs[name], functools.partial(new_kwargs.__setitem__, name)
            else:
                continue
            if _is_array_type(annotation):
                a = _to_array(value)
                if a is not None:
                    put(a)
                    changed = True
            elif _is_array_list_type(annotation) and isinstance(value, np.ndarray) and value.ndim == 2:
                put([np.asarray(row, dtype=np.float64) for row in value])  # rows of a 2-D array
                changed = True
            elif _is_array_list_type(annotation) and isinstance(value, (list, tuple)):
                items = [_to_array(v) for v in value]
                if any(a is not None for a in items):
                    put([v if a is None else a for v, a in zip(value, items)])
                    changed = True
        if changed:
            return tuple(new_args), new_kwargs
    return None


def _shape_text(annotation):
    m = re.search(r"shape=\(([^)]*)\)", annotation)
    dims = m.group(1).count("*") if m else 1
    return {1: "a 1-D float array", 2: "a 2-D float array (matrix)"}.get(dims, f"a {dims}-D float array")


def _expected(annotation):
    optional = annotation.endswith("| None")
    core = annotation[: -len("| None")].strip() if optional else annotation
    if _is_array_type(core):
        text = _shape_text(core)
    elif _is_array_list_type(core):
        text = "a list of " + _shape_text(core[core.index("[") + 1:]).replace("a ", "", 1) + "s"
    elif core.startswith(("collections.abc.Sequence[", "list[")):
        text = "a list of " + _expected(core[core.index("[") + 1: -1])
    elif core.startswith("locomo._core."):
        text = "a locomo." + core[len("locomo._core."):]
    else:
        text = {"float": "a number", "int": "an integer", "bool": "True or False", "str": "a string"}.get(core, core)
    return text + (" or None" if optional else "")


def _described(value):
    if value is None:
        return "None"
    if isinstance(value, np.ndarray):
        return f"a {value.ndim}-D {value.dtype} array of shape {value.shape}"
    if isinstance(value, (list, tuple)):
        kinds = sorted({type(v).__name__ for v in value})
        return f"a {type(value).__name__} of {len(value)} item(s) ({', '.join(kinds) or 'empty'})"
    if isinstance(value, str):
        return f"the string {value!r}"
    return f"{type(value).__module__.replace('locomo._core', 'locomo')}.{type(value).__name__}".replace("builtins.", "")


def _fits(annotation, value):
    """Would nanobind accept value for this annotation? (a conservative guess, for the message only)"""
    if annotation is None:
        return True
    if annotation.endswith("| None"):
        if value is None:
            return True
        annotation = annotation[: -len("| None")].strip()
    if _is_array_type(annotation):
        if not isinstance(value, np.ndarray) or value.dtype != np.float64:
            return False
        return value.ndim == _shape_text(annotation).count("2-D") + 1
    if annotation.startswith("locomo._core."):
        import locomo._core as core
        cls = getattr(core, annotation[len("locomo._core."):].split("[")[0], None)
        return cls is None or isinstance(value, cls)
    if annotation == "float":
        return isinstance(value, (int, float, np.floating, np.integer)) and not isinstance(value, bool)
    if annotation == "int":
        return isinstance(value, (int, np.integer)) and not isinstance(value, bool)
    if annotation == "bool":
        return isinstance(value, (bool, np.bool_))
    if annotation == "str":
        return isinstance(value, str)
    if annotation.startswith(("collections.abc.Sequence[", "list[")):
        inner = annotation[annotation.index("[") + 1: -1]
        return isinstance(value, (list, tuple)) and all(_fits(inner, v) for v in value)
    return True


def _explanation(qualname, fn, args, kwargs, has_self=None):
    lines = []
    for signature in _signatures(fn):
        params = _parameters(signature)
        bound = _bind(params, args, kwargs) if params is not None else None
        if bound is None:
            continue
        missing = [p[0] for p in params if p[0] not in bound and not p[2] and p[0] != "self"]
        if missing:
            lines.append(f"{qualname}(): missing argument '{missing[0]}'")
            continue
        for name, annotation, _ in params:
            if name in bound and name != "self" and not _fits(annotation, bound[name]):
                what = f"{qualname[:-2]}" if qualname.endswith(" =") else f"{qualname}(): argument '{name}'"
                lines.append(f"{what} must be {_expected(annotation)}, got {_described(bound[name])}")
                break
    if not lines:
        n = len(args) - (1 if (has_self if has_self is not None else "." in qualname) else 0)
        return f"{qualname}(): no signature takes these {n} argument(s); see help(locomo.{qualname})"
    return lines[0] if len(set(lines)) == 1 else "; or ".join(dict.fromkeys(lines))


def _call_explained(fn, qualname, args, kwargs, has_self=None):
    """fn(*args, **kwargs); if nanobind refuses the arguments, once more with lists of numbers as arrays,
    else a TypeError naming the argument."""
    try:
        return fn(*args, **kwargs)
    except TypeError as error:
        if _INCOMPATIBLE not in str(error):
            raise
    fixed = _coerced(fn, args, kwargs)
    if fixed is not None:
        try:
            return fn(*fixed[0], **fixed[1])
        except TypeError as error:
            if _INCOMPATIBLE not in str(error):
                raise
    raise TypeError(_explanation(qualname, fn, args, kwargs, has_self)) from None


def wrap(fn, qualname):
    def checked(*args, **kwargs):
        return _call_explained(fn, qualname, args, kwargs)

    checked.__name__ = qualname.split(".")[-1].rstrip(" =")
    checked.__qualname__ = qualname
    doc = getattr(fn, "__doc__", None)
    checked.__doc__ = doc if isinstance(doc, str) else None
    checked.__wrapped_nb__ = fn
    return checked


def constructor_call(cls, instance, args, kwargs):
    """Called by the last __init__ overload of every class (bindings/module.cpp), which declines while
    this runs: the constructors again with nanobind's implicit conversions, then once with lists of
    numbers as arrays, else a TypeError naming the argument."""
    return _call_explained(cls.__init__, cls.__name__, (instance,) + tuple(args), kwargs, has_self=True)


def _is_nb_function(obj):
    return type(obj).__name__ in ("nb_func", "nb_method")


def install(module):
    """Wraps the functions, methods, static methods and property setters of a nanobind module.
    (Constructors are nanobind's own: their last overload calls constructor_call.)"""
    for name, obj in list(vars(module).items()):
        if _is_nb_function(obj):
            setattr(module, name, wrap(obj, name))
        elif isinstance(obj, type) and obj.__module__ == module.__name__:
            for attr, member in list(vars(obj).items()):
                qualname = f"{name}.{attr}"
                if attr.startswith("__") and attr not in ("__call__", "__getitem__", "__contains__"):
                    continue
                if _is_nb_function(member):
                    setattr(obj, attr, wrap(member, qualname))
                elif isinstance(member, staticmethod) and _is_nb_function(member.__func__):
                    setattr(obj, attr, staticmethod(wrap(member.__func__, qualname)))
                elif isinstance(member, property) and member.fset is not None and _is_nb_function(member.fset):
                    setattr(obj, attr, property(member.fget, wrap(member.fset, f"{name}.{attr} ="), member.fdel,
                                                member.__doc__))
