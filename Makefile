# snakesense: `make demo` and `make test` set everything up in .venv on a fresh machine.
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
DEPS   := $(VENV)/.deps-installed
JOBS   ?= 2

.PHONY: demo test check-layout test-c test-fuzz test-web test-py web install bench embedded clean

# The virtual environment with the build tools and every runtime and test dependency.
$(DEPS): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q "scikit-build-core==1.1.2" "nanobind==3.1.0"
	$(PY) -m pip install -q --no-build-isolation -e ".[test]"
	touch $@

# The browser viewer (web/, TypeScript + three.js) built by Vite into src/snakesense/live/static/ (git-ignored).
WEB_STAMP   := web/node_modules/.package-lock.json
WEB_BUNDLE  := src/snakesense/live/static/index.html
WEB_SOURCES := $(wildcard web/src/*.ts web/src/*.css) web/index.html web/vite.config.ts web/tsconfig.json

$(WEB_STAMP): web/package.json web/package-lock.json
	cd web && npm ci --no-audit --no-fund

$(WEB_BUNDLE): $(WEB_STAMP) $(WEB_SOURCES)
	cd web && npm run build

web: $(WEB_BUNDLE)

# Build and install snakesense into .venv, editable: Python edits are live, C changes need `make install`.
install: $(DEPS) web
	$(PY) -m pip install -q --no-build-isolation --no-deps -e .

demo: install
	$(VENV)/bin/snakesense demo

# The C core's and the node firmware's tests (double and float builds, under ASan/UBSan).
test-c:
	cmake -S . -B build/ctest -G Ninja -DSS_BUILD_TESTS=ON -DSS_SANITIZE=ON -DCMAKE_BUILD_TYPE=Debug >/dev/null
	cmake --build build/ctest -j$(JOBS)
	ctest --test-dir build/ctest --output-on-failure --no-tests=error

# The WT901/CAN parsers under libFuzzer with ASan/UBSan for a bounded time (installs clang if missing).
test-fuzz:
	FUZZ_SECONDS=$${FUZZ_SECONDS:-60} core/fuzz/run.sh

test-web: $(WEB_STAMP)
	cd web && npm test

test-py: install
	$(PY) -m pytest -q -n $(JOBS)

check-layout:
	$(PYTHON) tools/check_layout.py

test: check-layout test-c test-fuzz test-web test-py

# bench/README.md: the core, the sensors and the CLI (run.py), the viewer's JSON and binary frames, a
# 5-minute soak of a live run (issue 15; the hour: bench/bench_soak.py --minutes 60).
bench: install
	$(PY) bench/run.py
	$(PY) bench/bench_viewer.py
	$(PY) bench/bench_soak.py --minutes 5

# The core on a Cortex-M4F and the node firmware on the AT90CAN128 (docs/embedded.md): cross builds
# with a link check, the C tests on the emulated MCU, the QEMU HIL test, flash/RAM and per-frame cost
# -> build/embedded/report.json. Needs Debian's gcc-arm-none-eabi, libnewlib-arm-none-eabi,
# qemu-system-arm, gcc-avr and avr-libc (.ci/run installs them); no virtual environment, except that
# the HIL tests (embedded/test_qemu_hil.py, and validate hil --target qemu in
# tests/test_validate_target_qemu.py) run with $(PY) when it exists (make install first).
# Without it the HIL tests are skipped, unless HIL=required (which also fails any of their skips).
EMB := build/embedded
embedded:
	cmake -S embedded -B $(EMB)/arm -G Ninja -DCMAKE_TOOLCHAIN_FILE=$(CURDIR)/embedded/cmake/arm-none-eabi.cmake >/dev/null
	cmake --build $(EMB)/arm -j$(JOBS)
	cmake -S embedded/avr -B $(EMB)/avr -G Ninja -DCMAKE_TOOLCHAIN_FILE=$(CURDIR)/embedded/cmake/avr.cmake >/dev/null
	cmake --build $(EMB)/avr -j$(JOBS)
	rm -f $(EMB)/hil.json
	@if [ -x $(PY) ]; then echo "SNAKESENSE_HIL=$(HIL) $(PY) -m pytest embedded/test_qemu_hil.py tests/test_validate_target_qemu.py"; \
	  SNAKESENSE_HIL=$(HIL) $(PY) -m pytest -q -p no:cacheprovider embedded/test_qemu_hil.py tests/test_validate_target_qemu.py; \
	elif [ "$(HIL)" = required ]; then echo "make embedded: HIL=required, but there is no $(PY) (make install)" >&2; exit 1; \
	else echo "make embedded: the QEMU HIL test is SKIPPED: no $(PY) (run make install first)"; fi
	$(PYTHON) embedded/report.py --build $(EMB) --jobs $(JOBS)

clean:
	rm -rf build $(VENV) src/snakesense/live/static web/node_modules
