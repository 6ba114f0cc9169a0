# maglab: the two commands of the README.
#   make run   - the main job: the controller comparison on the inteco-rig preset (out/)
#   make test  - lint, the compiled kernels into the cache on every core (maglab precompile),
#                the test suite (in parallel, the real-time tests after it, alone)
PYTHON ?= python3.11
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed

.PHONY: run test lint clean

$(BIN)/python:
	$(PYTHON) -m venv $(VENV) || python3 -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip

$(STAMP): pyproject.toml | $(BIN)/python
	$(BIN)/python -m pip install -q -e '.[test]'
	touch $(STAMP)

run: $(STAMP)
	$(BIN)/maglab compare --out out

lint: $(STAMP)
	$(BIN)/ruff check .

# the kernels compiled once on every core (instead of by each test worker and subprocess),
# the suite on every core, then the real-time runs alone (they measure deadlines)
test: lint
	$(BIN)/maglab precompile
	MPLBACKEND=Agg $(BIN)/python -m pytest -n auto --dist loadfile -m "not realtime"
	MPLBACKEND=Agg $(BIN)/python -m pytest -m realtime

clean:
	rm -rf $(VENV) out .pytest_cache
