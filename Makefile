# roloma: the two commands are `make demo` and `make test`.
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed
OUT    ?= out

.PHONY: demo test bench install clean

$(VENV)/bin/python:
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip

$(STAMP): pyproject.toml | $(VENV)/bin/python
	$(PY) -m pip install --quiet -e '.[all,test]'
	$(PY) -m roloma.solve.riccati_kernels
	touch $(STAMP)

install: $(STAMP)

## demo: set up, then run the main job on the default robot and task
demo: $(STAMP)
	$(PY) -m roloma demo --out $(OUT)

## test: set up, then run the test suite
test: $(STAMP)
	$(PY) -m pytest -q

## bench: NLP Problems 1-3 vs the paper's Tables I and II, and building blocks
bench: $(STAMP)
	$(PY) -m roloma bench --nlp --json $(OUT)/bench.json

clean:
	rm -rf $(VENV) $(OUT)
