# One-line entry points. `make demo` and `make test` each build .venv from nothing first.
PYTHON ?= $(shell command -v python3.11 || command -v python3)
VENV   ?= .venv
# test processes for make test (pytest-xdist; one file at a time per process, in collection
# order: tests/conftest.py puts the longest first); 0: one process
TEST_WORKERS ?= 2
BIN    := $(VENV)/bin

.PHONY: demo test lint bench venv clean

$(BIN)/clearmon: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[test]'
	@touch $@

venv: $(BIN)/clearmon

demo: venv
	$(BIN)/clearmon demo $(ARGS)

test: venv
	$(BIN)/python -m pytest -q -n $(TEST_WORKERS) --dist loadfile --no-loadscope-reorder

lint: venv
	$(BIN)/ruff check . && $(BIN)/ruff format --check . && $(BIN)/mypy

bench: venv
	$(BIN)/clearmon bench

clean:
	rm -rf $(VENV) clearmon-data build *.egg-info
