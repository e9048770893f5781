# Two entry points for a fresh machine: `make demo` and `make test`.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo demo-hand test setup bench bench-quick clean

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q torch==2.13.0
	$(BIN)/python -m pip install -q -e '.[test]'
	touch $(STAMP)

setup: $(STAMP)

demo: $(STAMP)
	$(BIN)/spectralmesh demo --out runs/demo

# shapes that bend (docs/data_anny.md): 1,000 posed hands, their closed-form model, a pose map, the report
demo-hand: $(STAMP)
	$(BIN)/spectralmesh data anny --part hand --n 1000 --seed 0 --quiet --overwrite --out runs/demo_hand/data
	$(BIN)/spectralmesh prepare runs/demo_hand/data --k 135 --align fixed --quiet --overwrite --out runs/demo_hand/prep
	$(BIN)/spectralmesh train runs/demo_hand/prep --preset pca --overwrite --out runs/demo_hand/model
	$(BIN)/spectralmesh pose fit --model runs/demo_hand/model --overwrite --out runs/demo_hand/pose
	$(BIN)/spectralmesh evaluate runs/demo_hand/data --preset pca --variants spectral_pca,pca64 --k 135 --quiet --overwrite --out runs/demo_hand/eval
	@echo "report: runs/demo_hand/eval/report.md; studio: $(BIN)/spectralmesh studio --pose-map runs/demo_hand/pose"

test: $(STAMP)
	$(BIN)/python -m pytest -q tests research/tests tools/docs/tests

bench: $(STAMP)
	$(BIN)/spectralmesh bench all --overwrite --json runs/bench/all.json

# every benchmark at its smallest settings (a minute or two on 2 cores): checks that each one runs
bench-quick: $(STAMP)
	$(BIN)/spectralmesh bench all --quick --overwrite --json runs/bench/quick.json

clean:
	rm -rf runs .pytest_cache
