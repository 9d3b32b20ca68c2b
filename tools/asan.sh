#!/usr/bin/env bash
# `make test-asan`: the C++ extension built with AddressSanitizer + UndefinedBehaviorSanitizer in its own
# folder (build/asan), and the test suite run on it (the main build and virtualenv stay untouched).
# Arguments go to pytest; test paths among them replace the whole suite (absolute paths: pytest runs
# from the sanitized package's folder).
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT=$PWD
OUT=$ROOT/build/asan
PY=$ROOT/.venv/bin/python
# nonnull-attribute is left out: nanobind's Eigen caster memcpy's zero-size arrays from null (its header)
SAN="-fsanitize=address,undefined -fno-sanitize=nonnull-attribute -fno-omit-frame-pointer -fno-sanitize-recover=undefined"
# NDEBUG as in the Release build: Pinocchio's debug assertions would abort on the non-finite trial states
# that a diverging line-search rollout produces and the solvers reject (its firstOrderNormalize on NaN)
cmake -S "$ROOT" -B "$OUT/cmake" -G Ninja -DCMAKE_BUILD_TYPE=Sanitize -DCMAKE_CXX_FLAGS_SANITIZE="-O1 -DNDEBUG" \
  -DCMAKE_C_FLAGS_SANITIZE="-O1 -DNDEBUG" -DPython_EXECUTABLE="$PY" \
  -DCMAKE_MAKE_PROGRAM="$ROOT/.venv/bin/ninja" \
  -DCMAKE_CXX_FLAGS="$SAN" -DCMAKE_C_FLAGS="$SAN" \
  -DCMAKE_SHARED_LINKER_FLAGS="-fsanitize=address,undefined" -DCMAKE_MODULE_LINKER_FLAGS="-fsanitize=address,undefined" >/dev/null
cmake --build "$OUT/cmake" --target _core -j 2  # each sanitized TU takes 2-3 GB to compile
# the package: the Python sources plus the sanitized extension
rm -rf "$OUT/pkg" && mkdir -p "$OUT/pkg"
cp -r "$ROOT/python/locomo" "$OUT/pkg/locomo"
cp "$OUT"/cmake/_core*.so "$OUT/cmake/_build_config.py" "$OUT/pkg/locomo/"
# an interpreter that sees the main virtualenv's packages but not its editable locomo (a path listed in a
# .pth file is added without running that folder's own .pth files)
if [ ! -x "$OUT/venv/bin/python" ]; then
  BASE=$("$PY" -c 'import sys; print(getattr(sys, "_base_executable", sys.executable))')
  "$BASE" -m venv --without-pip "$OUT/venv"
fi
SITE=$("$PY" -c 'import sysconfig; print(sysconfig.get_paths()["purelib"])')
OWN=$("$OUT/venv/bin/python" -c 'import sysconfig; print(sysconfig.get_paths()["purelib"])')
VER=$("$PY" -c 'import sys; print(f"python{sys.version_info[0]}.{sys.version_info[1]}")')
printf '%s\n%s\n' "$SITE" "$SITE/cmeel.prefix/lib/$VER/site-packages" > "$OWN/zz_main_packages.pth"
RUNTIME="$(gcc -print-file-name=libasan.so):$(gcc -print-file-name=libubsan.so)"
# leaks are not checked (the interpreter keeps its objects at exit); the allocation-counter tests preload
# their own library, which the sanitizer runtime must precede, and the huge-page tests (ASan's allocator
# does not use the brk heap) run in the normal build only
# test paths among the arguments replace the whole suite
paths=0
for a in "$@"; do [ -e "$a" ] && paths=1; done
[ "$paths" = 1 ] || set -- "$@" "$ROOT/tests"
cd "$OUT/pkg"
env ASAN_OPTIONS=detect_leaks=0:abort_on_error=1:strict_init_order=1 \
    UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1 LD_PRELOAD="$RUNTIME" PYTHONPATH="$OUT/pkg" \
    FUZZ_EXAMPLES="${FUZZ_EXAMPLES:-300}" \
    "$OUT/venv/bin/python" -m pytest -q -p no:cacheprovider --rootdir "$ROOT" -c "$ROOT/pyproject.toml" \
    --deselect "$ROOT/tests/test_no_allocation.py" --deselect "$ROOT/tests/test_memory.py" \
    --ignore "$ROOT/tests/test_viz.py" "$@"
