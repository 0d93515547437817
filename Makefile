# The few targets people type. Each creates .venv when missing and installs the project into it
# from the committed lock, requirements.lock: the same versions on every machine and every day.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed-stamp
LOCK   := requirements.lock
UV     := uv==0.13.15
# Test processes (pytest-xdist): the suite halves on two cores; TEST_JOBS=0 runs it in one process.
TEST_JOBS ?= 2

.PHONY: demo test lint coverage bench docs lock clean fuzz

# The lock's exact versions first (setuptools among them, for the build), then the project itself
# without resolving anything again (--no-deps, --no-build-isolation). compat: the editable install
# is a path entry, so that type checkers (mypy on a user's own scripts) find the package as Python does.
# Last, the numba loops are compiled and cached, so that the first run is as fast as the next.
$(STAMP): $(LOCK) pyproject.toml Makefile
	@echo "Installing impplan and its locked dependencies into $(VENV) (a minute or two the first time)"
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --disable-pip-version-check -r $(LOCK)
	$(BIN)/python -m pip install --quiet --disable-pip-version-check --no-deps --no-build-isolation \
		-e . --config-settings editable_mode=compat
	$(BIN)/python -m impplan_cli.cli.precompile
	touch $(STAMP)

# Refresh the lock on purpose (the newest versions pyproject.toml allows, for every platform and
# Python >= 3.10), then review and commit it; make test never changes it.
lock:
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --disable-pip-version-check $(UV)
	printf 'setuptools>=64\n' | $(BIN)/uv pip compile pyproject.toml - --all-extras --universal \
		--python-version 3.10 --no-header --annotation-style line --quiet -o $(LOCK).new
	{ echo "# impplan's lock: what make test and make demo install. Made by make lock from pyproject.toml"; \
	  echo "# (every extra) and the build's setuptools; edit pyproject.toml, never this file."; \
	  cat $(LOCK).new; } > $(LOCK) && rm -f $(LOCK).new
	@echo "$(LOCK) refreshed: run make test, then review and commit it"

demo: $(STAMP)
	PATH="$(CURDIR)/$(BIN):$$PATH" bash scripts/demo.sh

lint: $(STAMP)
	$(BIN)/ruff check impplan_cli tests benchmarks
	$(BIN)/ruff format --check impplan_cli tests benchmarks
	$(BIN)/mypy impplan_cli benchmarks

test: lint
	MPLBACKEND=Agg $(BIN)/pytest -n $(TEST_JOBS) --dist loadgroup -q

# The same suite measuring which lines and branches it runs (coverage's tracer about doubles
# the suite's time, so make test leaves it out).
coverage: $(STAMP)
	MPLBACKEND=Agg $(BIN)/pytest -n $(TEST_JOBS) --dist loadgroup --cov --cov-report=term:skip-covered -q

# A long fuzz run over the readers and input files (docs/development.md); new seeds each run.
fuzz: $(STAMP)
	IMPPLAN_FUZZ=long MPLBACKEND=Agg $(BIN)/pytest -q -p no:cacheprovider tests/test_fuzz.py

docs: $(STAMP)
	$(BIN)/python -m impplan_cli.cli.reference > docs/commands.md
	PATH="$(CURDIR)/$(BIN):$$PATH" bash scripts/paper_figures.sh docs/figures

bench: $(STAMP)
	PATH="$(CURDIR)/$(BIN):$$PATH" $(BIN)/python -m benchmarks

clean:
	rm -rf $(VENV) demo_output .pytest_cache .mypy_cache .ruff_cache .coverage
