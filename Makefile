# Two entry points for a fresh machine: `make demo` and `make test`.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo test setup bench bench-quick clean

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q torch==2.13.0
	$(BIN)/python -m pip install -q -e '.[test]'
	touch $(STAMP)

setup: $(STAMP)

demo: $(STAMP)
	$(BIN)/spectralmesh demo --out runs/demo

test: $(STAMP)
	$(BIN)/python -m pytest -q tests

bench: $(STAMP)
	$(BIN)/spectralmesh bench all --overwrite --json runs/bench/all.json

# every benchmark at its smallest settings (a minute or two on 2 cores): checks that each one runs
bench-quick: $(STAMP)
	$(BIN)/spectralmesh bench all --quick --overwrite --json runs/bench/quick.json

clean:
	rm -rf runs .pytest_cache
