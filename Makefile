# Two entry points on a fresh clone with only python3 and make:
#   make demo   set up .venv if needed, run the main job, print its summary
#   make test   set up .venv if needed, lint, type-check and run the tests
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed-stamp
DEMO_OUT ?= runs/demo

.PHONY: demo test lint typecheck pytest bench clean venv

venv: $(STAMP)

$(STAMP): pyproject.toml
	@test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet -e '.[dev,talos,qp-backends,cluster]'
	@touch $(STAMP)

demo: $(STAMP)
	$(BIN)/slipwalk walk --out $(DEMO_OUT) --overwrite

lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/lint-imports --no-cache

typecheck: $(STAMP)
	$(BIN)/mypy

pytest: $(STAMP)
	$(BIN)/pytest

test: lint typecheck pytest

bench: $(STAMP)
	$(BIN)/slipwalk bench --out runs/bench

clean:
	rm -rf $(VENV) runs build *.egg-info
