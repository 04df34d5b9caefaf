# Apogee — the two set-up commands are `make demo` and `make test` (see README.md).
VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

.PHONY: demo test native warm lint bench system-deps clean

$(STAMP): pyproject.toml
	test -x $(PY) || python3 -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[test]'
	touch $(STAMP)

system-deps:
	bash .ci/system-deps

# the kernels Python calls, compiled ahead of time into an extension module (about a minute, once per
# version of the estimator's sources; estimator/native): apogee estimate, the station and its worker
# then run without numba. Without it (a failed build) numba compiles them at their first call.
native: $(STAMP)
	-$(PY) -m estimator.native.build

# numba's cache of every kernel (most of a minute on a fresh clone), for what calls kernels with other
# argument types than the build's (the tests' pure forms): paid here, not in whichever test runs first
warm: native
	APOGEE_NATIVE=0 $(PY) -m estimator.warmup
	APOGEE_NATIVE=0 $(PY) -m replay.csv_text

demo: native
	$(VENV)/bin/apogee demo $(DEMO_ARGS)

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
