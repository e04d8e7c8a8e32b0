# `make test` and `make demo` work on a fresh machine: they create .venv when it is missing.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

.PHONY: test demo lint clean postgres

$(PY):
	$(PYTHON) -m venv $(VENV)

# The pinned CPU wheel first: an open torch range alone would let pip fetch a multi-GB CUDA build.
$(STAMP): $(PY) pyproject.toml
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q torch==2.13.0
	$(PY) -m pip install -q -e ".[test]"
	touch $(STAMP)

# The sweep tests start a throwaway PostgreSQL server; install the server if it is missing.
postgres:
	@ls /usr/lib/postgresql/*/bin/initdb >/dev/null 2>&1 || command -v initdb >/dev/null 2>&1 || \
		(apt-get update -q && DEBIAN_FRONTEND=noninteractive apt-get install -y -q postgresql)

# two workers: one per core
test: $(STAMP) postgres
	$(VENV)/bin/ruff check src tests benchmarks
	$(PY) -m pytest -n 2

demo: $(STAMP)
	$(PY) -m stable_metarl.cli demo

lint: $(STAMP)
	$(VENV)/bin/ruff check src tests benchmarks

clean:
	rm -rf $(VENV) runs
