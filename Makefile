# The two commands of the README: `make demo` and `make test`. Both set the environment up first.
VENV ?= .venv
RIGOR := $(VENV)/bin/rigor
PYTEST := $(VENV)/bin/python -m pytest
export PREFECT_HOME ?= $(CURDIR)/.prefect
export DO_NOT_TRACK := 1
export PREFECT_SERVER_ANALYTICS_ENABLED := false
export PREFECT_SERVER_EPHEMERAL_STARTUP_TIMEOUT_SECONDS := 90
export MPLBACKEND := Agg

.PHONY: env demo test test-fast bench clean
env:
	@VENV=$(VENV) scripts/setup-env.sh

demo: env
	$(RIGOR) demo --out runs/demo

test: env
	$(PYTEST) -q -m "not gpu"

test-fast: env
	$(PYTEST) -q -m "not gpu and not slow"

bench: env
	$(VENV)/bin/python bench/render.py

clean:
	rm -rf runs .pytest_cache
