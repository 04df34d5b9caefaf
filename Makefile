# Apogee — the two set-up commands are `make demo` and `make test` (see README.md).
VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

.PHONY: demo test warm lint bench system-deps clean

$(STAMP): pyproject.toml
	test -x $(PY) || python3 -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[test]'
	touch $(STAMP)

system-deps:
	bash .ci/system-deps

# numba compiles each kernel at its first call (most of a minute on a fresh clone): pay it here,
# not in the demo's first state or in whichever test runs first
warm: $(STAMP)
	$(PY) -m estimator.warmup
	$(PY) -m replay.csv_text

demo: warm
	$(VENV)/bin/apogee demo

test: $(STAMP) system-deps
	$(VENV)/bin/ruff check .
	$(MAKE) warm
	$(VENV)/bin/pytest

bench: $(STAMP)
	$(PY) -m bench

lint: $(STAMP)
	$(VENV)/bin/ruff check .

clean:
	rm -rf $(VENV) build *.egg-info
