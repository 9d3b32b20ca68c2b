# locomo — two commands on a fresh machine: `make demo` and `make test` (see README).
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
PIP    := $(VENV)/bin/pip
STAMP  := $(VENV)/.deps-stamp
# the C++ core's SIMD: auto (AVX2+FMA when the CPU has them), avx2, or baseline (bitwise reproducible
# results: docs/performance.md, Build)
SIMD   ?= auto

.PHONY: demo test bench build clean mutation feasibility-models browser egl sim-table fuzz test-asan

$(STAMP): requirements.txt
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PIP) install -q --upgrade pip
	$(PIP) install -q -r requirements.txt
	touch $(STAMP)

# Editable install: rebuilding after editing one C++ file recompiles only that translation unit
# (scikit-build-core keeps build/ between runs). Same command: `make build`.
build: $(STAMP)
	mkdir -p build && flock build/.lock $(PIP) install -q --no-build-isolation --no-deps -e . -Ccmake.define.CMAKE_BUILD_TYPE=Release \
	  -Ccmake.define.LOCOMO_SIMD=$(SIMD)

demo: build
	$(PY) -m locomo.demo

# The C++ package first (install, the example and the C++ tests through find_package, ctest), then pytest.
test: build browser egl
	tools/cpp_package.sh
	$(PY) -m pytest -q tests

# The viewer's test loads its HTML in Debian's chromium (driven by playwright, which can't fetch a browser).
browser:
	command -v chromium >/dev/null || (apt-get update && apt-get install -y chromium)

bench: build
	$(PY) bench/run_all.py

# A long fuzz run of the whole Python API (tests/test_fuzz.py runs a bounded one): crashes 0, hangs 0.
fuzz: build
	FUZZ_EXAMPLES=$${FUZZ_EXAMPLES:-20000} FUZZ_SEEDS=$${FUZZ_SEEDS:-1,2,3,4} FUZZ_TIMEOUT=3600 \
	  $(PY) -m pytest -q tests/test_fuzz.py

# The test suite on an AddressSanitizer + UndefinedBehaviorSanitizer build of the extension (build/asan).
test-asan: build
	tools/asan.sh

# Off-screen OpenGL (EGL, Mesa's software renderer) for the simulation GIFs (locomo simulate --gif).
egl:
	ldconfig -p | grep -q libEGL_mesa.so.0 || (apt-get update && apt-get install -y libegl1 libegl-mesa0 libgl1-mesa-dri)

# Every legged scenario under every controller in MuJoCo (docs/simulation.md): the README's table, ~10 min.
sim-table: build
	nice -n 10 $(PY) bench/sim_table.py

# Mutation testing (not in CI; ~1-2 min per mutant): a private copy of HEAD in a temporary folder is mutated,
# rebuilt and tested one mutation at a time; results in tools/mutation/ (docs/testing.md).
# MUTATION_ARGS passes options, e.g. MUTATION_ARGS="--stop-at 18:00" or "--only rk4-luu-cross-half".
mutation: $(STAMP)
	nice -n 19 $(PY) tools/mutation/run.py $(MUTATION_ARGS)

# The shipped feasibility models (docs/feasibility.md): ~5 min on 2 cores; copy results/feasibility/*.json
# to python/locomo/feasibility/models/ to ship new ones.
feasibility-models: build
	nice -n 10 $(PY) -m locomo feasibility learn talos --out results/feasibility
	nice -n 10 $(PY) -m locomo feasibility learn anymal --out results/feasibility

clean:
	rm -rf build
