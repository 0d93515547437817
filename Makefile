# The few targets people type. Each creates .venv when missing and installs the project into it.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed-stamp

.PHONY: demo test lint bench docs clean

# compat: the editable install is a path entry, so that type checkers (mypy on a user's own
# scripts) find the package as Python does.
$(STAMP): pyproject.toml Makefile
	@echo "Installing impplan and its dependencies into $(VENV) (a minute or two the first time)"
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --disable-pip-version-check -e '.[test]' \
		--config-settings editable_mode=compat
	touch $(STAMP)

demo: $(STAMP)
	PATH="$(CURDIR)/$(BIN):$$PATH" bash scripts/demo.sh

lint: $(STAMP)
	$(BIN)/ruff check impplan_cli tests benchmarks
	$(BIN)/ruff format --check impplan_cli tests benchmarks
	$(BIN)/mypy impplan_cli benchmarks

test: lint
	MPLBACKEND=Agg $(BIN)/pytest --cov --cov-report=term:skip-covered -q

docs: $(STAMP)
	$(BIN)/python -m impplan_cli.cli.reference > docs/commands.md
	PATH="$(CURDIR)/$(BIN):$$PATH" bash scripts/paper_figures.sh docs/figures

bench: $(STAMP)
	PATH="$(CURDIR)/$(BIN):$$PATH" $(BIN)/python -m benchmarks

clean:
	rm -rf $(VENV) demo_output .pytest_cache .mypy_cache .ruff_cache .coverage
