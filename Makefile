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
	touch $(STAMP)

install: $(STAMP)

## demo: set up, then run the main job on the default robot and task
demo: $(STAMP)
	$(PY) -m roloma demo --out $(OUT)

## test: set up, then run the test suite
test: $(STAMP)
	$(PY) -m pytest -q

## bench: building-block timings (CasADi VM vs compiled vs Pinocchio)
bench: $(STAMP)
	$(PY) -m roloma bench

clean:
	rm -rf $(VENV) $(OUT)
