# Apogee — the two set-up commands are `make demo` and `make test` (see README.md).
VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

.PHONY: demo test lint bench system-deps clean

$(STAMP): pyproject.toml
	test -x $(PY) || python3 -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[test]'
	touch $(STAMP)

system-deps:
	bash .ci/system-deps

demo: $(STAMP)
	$(PY) -m estimator.warmup
	$(PY) -m replay.csv_text
	$(VENV)/bin/apogee demo

test: $(STAMP) system-deps
	$(VENV)/bin/ruff check .
	$(PY) -m estimator.warmup
	$(PY) -m replay.csv_text
	$(VENV)/bin/pytest

bench: $(STAMP)
	$(PY) -m bench

lint: $(STAMP)
	$(VENV)/bin/ruff check .

clean:
	rm -rf $(VENV) build *.egg-info
