# Two entry points (see README): `make demo` runs the quickstart, `make test` runs lint, types and tests.
# Both create .venv/ in the repo root and install what they need: the demo the package and its
# runtime dependencies only (about 25 s less than with the dev tools and Ray on 2 cores), the rest
# also the `dev` and `ray` extras.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
# The CPU build of torch lies on this machine kind's disk; override TORCH_SPEC elsewhere (any torch>=2.2 works).
TORCH_SPEC ?= torch==2.13.0

.PHONY: install demo test lint clean

$(VENV)/.runtime: pyproject.toml constraints.txt
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q -c constraints.txt "$(TORCH_SPEC)"
	$(BIN)/python -m pip install -q -c constraints.txt -e .
	touch $@

$(VENV)/.installed: $(VENV)/.runtime
	$(BIN)/python -m pip install -q -c constraints.txt -e ".[dev,ray]"
	touch $@

install: $(VENV)/.installed

demo: $(VENV)/.runtime
	$(BIN)/sightline study run quickstart --out out/quickstart

lint: install
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/mypy
	$(BIN)/lint-imports

test: lint
	$(BIN)/python -m pytest -q

clean:
	rm -rf $(VENV) out build .pytest_cache .mypy_cache .ruff_cache
	find . -path ./$(VENV) -prune -o -name __pycache__ -type d -prune -exec rm -rf {} +  # numba's caches too
