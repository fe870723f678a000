# The two promises of the README: `make run` and `make test` do all set-up on a fresh machine.
SHELL := /bin/bash
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
CHROMIUM ?= /usr/bin/chromium

.PHONY: run demo test lint typecheck jscheck pytest install browser postgres dicom3tools orthanc stress-ng population clean

# The console with a demo patient, presets, an approved gain model and the simulated robot on a phantom.
run: install
	$(BIN)/sonospine serve --demo

# The same scan without a browser: scans the default phantom and prints the angles and where the images are.
demo: install
	$(BIN)/sonospine demo

test: install browser postgres dicom3tools orthanc stress-ng lint typecheck jscheck pytest

# Re-installs whenever pyproject.toml changes; pip takes torch==2.13.0 from the local CPU wheel.
$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip setuptools wheel
	$(BIN)/python -m pip install --quiet -e ".[dev]"
	touch $(STAMP)

# numba's cache of the control tick's kernels, built here rather than by the first scan's worker (~50 s on a busy
# 2-core machine, past its start-up limit); again whenever a kernel's source changes (numba then rebuilds it).
WARM_STAMP := $(VENV)/.numba-warm
KERNEL_SOURCES := $(shell grep -rl --include=*.py 'numba.njit(cache=True)' controller)
$(WARM_STAMP): $(STAMP) $(KERNEL_SOURCES) controller/warmup.py
	$(BIN)/python -m controller.warmup
	touch $(WARM_STAMP)

install: $(STAMP) $(WARM_STAMP)

# Browser tests use Debian's chromium (browser downloads do not work on these machines).
browser:
	@test -x $(CHROMIUM) || { echo "installing chromium from Debian"; \
	  (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium >/dev/null) \
	  || echo "warning: could not install chromium; browser tests will fail"; }

# DICOM exports are validated with dciodvfy from Debian's dicom3tools when it is there.
dicom3tools:
	@command -v dciodvfy >/dev/null || { echo "installing dicom3tools from Debian"; \
	  (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq dicom3tools >/dev/null) \
	  || echo "warning: could not install dicom3tools; the dciodvfy checks will be skipped"; }

# The hospital archive of the tests: Debian's Orthanc with its DICOMweb and Modality Worklists plugins. The tests
# start their own server on free ports in a temporary folder (tests/orthanc.py); nothing runs as a service.
orthanc:
	@test -x /usr/sbin/Orthanc -a -f /usr/share/orthanc/plugins/libOrthancDicomWeb.so || { \
	  echo "installing orthanc and orthanc-dicomweb from Debian"; \
	  (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq orthanc orthanc-dicomweb >/dev/null) \
	  || echo "warning: could not install orthanc; the archive tests will fail"; }

# The timing-sensitive tests also run on a machine made busy by Debian's stress-ng (tests/load.py).
stress-ng:
	@command -v stress-ng >/dev/null || { echo "installing stress-ng from Debian"; \
	  (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq stress-ng >/dev/null) \
	  || echo "warning: could not install stress-ng; the tests under load will be skipped"; }

# The README's population table: N closed-loop scans on a local Ray (long: ~1 min of wall time a scan at best);
# the scans run niced, Ray's own processes not (its local start waits a fixed 30 s for them).
POPULATION_N ?= 200
POPULATION_SEED ?= 2026
population: install
	$(BIN)/sonospine eval population --count $(POPULATION_N) --seed $(POPULATION_SEED) --out out/population --nice 10

# PostgreSQL tests talk to the local server; start it if it is installed but down.
postgres:
	@pg_isready -q -h 127.0.0.1 -p 5432 2>/dev/null || { \
	  command -v pg_ctlcluster >/dev/null && \
	  pg_ctlcluster --skip-systemctl-redirect $$(ls /etc/postgresql | head -n1) main start && \
	  for i in $$(seq 1 30); do pg_isready -q -h 127.0.0.1 -p 5432 && break; sleep 0.5; done; } || true

lint: install
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/lint-imports

typecheck: install
	$(BIN)/mypy controller models backend cli

# The console's JavaScript: ESLint and TypeScript's checkJs, pinned in frontend/package.json (npm registry).
JS_STAMP := frontend/node_modules/.installed
$(JS_STAMP): frontend/package.json frontend/package-lock.json
	cd frontend && npm ci --no-audit --no-fund --loglevel=error
	touch $(JS_STAMP)

jscheck: $(JS_STAMP)
	cd frontend && npm run --silent lint && npm run --silent typecheck

pytest: install
	$(BIN)/pytest

clean:
	rm -rf $(VENV) .pytest_cache .mypy_cache .ruff_cache frontend/node_modules
