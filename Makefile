# The whole set-up is `make demo` and `make test`: each creates .venv when missing.
PY      ?= python3
VENV    := .venv
BIN     := $(VENV)/bin
# torch is pinned here (a CPU build that installs from a local file on these machines), not in pyproject.
TORCH   ?= torch==2.13.0
STAMP   := $(VENV)/.installed
DEMO    ?= demo_out
# pytest workers: 2 cores on the reference machine.
JOBS    ?= 2

.PHONY: demo test lint venv clean

venv: $(STAMP)

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q "$(TORCH)"
	$(BIN)/python -m pip install -q -e ".[dev]"
	touch $(STAMP)

test: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/lint-imports
	$(BIN)/python -m pytest -n $(JOBS) -q

lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/lint-imports

demo: $(STAMP)
	$(BIN)/distill demo $(DEMO)

clean:
	rm -rf $(DEMO) .pytest_cache
