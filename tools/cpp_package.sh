#!/usr/bin/env bash
# The C++ package, as a C++ user gets it: install locomo's headers, static libraries and CMake config
# from the main build (build/cpp-install), then build the example and the C++ tests against them with
# find_package(locomo) (build/cpp-tests), and run them with ctest.
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT=$PWD
PY=$ROOT/.venv/bin/python
BUILD=$(ls -d "$ROOT"/build/cp3* | head -n 1)
CMAKE=$ROOT/.venv/bin/cmake
CMEEL=$("$PY" -c "import os, sys; print(next(p for p in (os.path.join(d, 'cmeel.prefix') for d in sys.path) if os.path.isdir(p)))")
"$CMAKE" --install "$BUILD" --component cpp --prefix "$ROOT/build/cpp-install" >/dev/null
ROBOTS=$CMEEL/share/example-robot-data/robots
"$CMAKE" -S "$ROOT/tests/cpp" -B "$ROOT/build/cpp-tests" -G Ninja -DCMAKE_BUILD_TYPE=Release \
  -DCMAKE_MAKE_PROGRAM="$ROOT/.venv/bin/ninja" -DCMAKE_PREFIX_PATH="$ROOT/build/cpp-install;$CMEEL" \
  -DANYMAL_URDF="$ROBOTS/anymal_b_simple_description/robots/anymal.urdf" \
  -DANYMAL_SRDF="$ROBOTS/anymal_b_simple_description/srdf/anymal.srdf" >/dev/null
"$CMAKE" --build "$ROOT/build/cpp-tests"
"$ROOT/.venv/bin/ctest" --test-dir "$ROOT/build/cpp-tests" --output-on-failure
