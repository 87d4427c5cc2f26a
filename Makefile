# FDT Navigator — every target sets up .venv itself (python3 -m venv + pip install -e).
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
DEV    := $(VENV)/.installed-dev
SIM    := $(VENV)/.installed-sim
# `make serve` binds FDT_HOST / FDT_PORT / FDT_WORKERS when they are set (as the image does)
HOST    ?= $(or $(FDT_HOST),127.0.0.1)
PORT    ?= $(or $(FDT_PORT),8000)
WORKERS ?= $(or $(FDT_WORKERS),1)
# `make test` runs the suite on this many pytest-xdist processes (0: in this one), a file to each
TEST_WORKERS ?= 2

.PHONY: test lint format bench serve demo demo-quick sweep clean

# .venv must run Python 3.11 (pyproject's requires-python): one made by another python3 (3.12, an
# earlier run without PYTHON=python3.11) is made again with $(PYTHON), installs included; it was
# kept, and pip refused the project ("requires a different Python: 3.12.1").
IS_311 := import sys; sys.exit(sys.version_info[:2] != (3, 11))
ifneq ($(shell $(BIN)/python -c '$(IS_311)' >/dev/null 2>&1 && echo yes),yes)
.PHONY: $(BIN)/python $(DEV) $(SIM)
endif

# The first run installs quietly (about 45 s before `make serve` starts, in a review): say so.
$(BIN)/python:
	@echo "make: creating the environment $(VENV) with $(PYTHON)"
	$(PYTHON) -m venv --clear $(VENV)
	@$(BIN)/python -c '$(IS_311)' || { echo "make: $(PYTHON) is not Python 3.11, which" \
		"FDT Navigator needs: give one, e.g. make PYTHON=python3.11 ..." >&2; rm -rf $(VENV); exit 1; }
	$(BIN)/python -m pip install --quiet --upgrade pip

$(DEV): pyproject.toml | $(BIN)/python
	@echo "make: installing the service, the simulator and the development tools into $(VENV) (first run, or pyproject.toml changed; a few minutes, quietly)"
	$(BIN)/python -m pip install --quiet -e '.[dev]'
	touch $@ $(SIM)

$(SIM): pyproject.toml | $(BIN)/python
	@echo "make: installing the service and the simulator into $(VENV) (first run, or pyproject.toml changed; about a minute, quietly)"
	$(BIN)/python -m pip install --quiet -e '.[sim]'
	touch $@

lint: $(DEV)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/mypy

format: $(DEV)
	$(BIN)/ruff format .
	$(BIN)/ruff check --fix .

test: lint
	$(BIN)/pytest -n $(TEST_WORKERS) --dist loadfile

bench: $(DEV)
	$(BIN)/pytest tests/perf -m perf -s -p no:randomly

# FDT_LOG_LEVEL is read by the service for its own logs; uvicorn's (start-up, access) need the flag.
# The store is verified once before uvicorn (exit 3 on a refused start): with several workers
# uvicorn itself would exit 0 (docs/operations.md, "A start refused by FDT_VERIFY_ON_START").
# FDT_WORKERS=$(WORKERS): the workers and the check know how many there are (WORKERS > 1: the
# workers share their metrics in FDT_METRICS_DIR, which the check creates first).
serve: $(SIM)
	$(BIN)/python -m alembic -x newer=leave upgrade head
	FDT_WORKERS=$(WORKERS) $(BIN)/python -m service.runtime.verify
	FDT_WORKERS=$(WORKERS) $(BIN)/uvicorn --factory service.app:create_app --host $(HOST) --port $(PORT) \
		--workers $(WORKERS) --timeout-graceful-shutdown 8 --log-level $(or $(FDT_LOG_LEVEL),info) \
		--log-config deploy/logging.json

demo: $(SIM)
	$(BIN)/python -m sim_client demo --output demo-output

demo-quick: $(SIM)
	$(BIN)/python -m sim_client demo --quick --output demo-output

SEEDS ?= 0 1 2 3
JOBS ?= 2
sweep: $(SIM)
	$(BIN)/python -m sim_client sweep --seeds $(SEEDS) --jobs $(JOBS) --output sweep-output

clean:
	rm -rf $(VENV) demo-output sweep-output .pytest_cache .mypy_cache .ruff_cache
