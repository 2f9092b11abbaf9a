# `make run` and `make test` create .venv when it is missing and install into it first.
VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

.PHONY: install run quickstart test clean

$(STAMP): pyproject.toml
	[ -x $(PY) ] || python3 -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	# the CPU wheel of torch first: a bare `torch` requirement may pull a multi-GB CUDA build
	$(PY) -m pip install -q torch==2.13.0
	$(PY) -m pip install -q -e ".[test]"
	touch $(STAMP)

install: $(STAMP)

run: install  ## the paper's protocol: PPO on Damaged HalfCheetah Velocity, 8 tasks x 1M steps
	$(PY) -m safecrl $(ARGS)

quickstart: install  ## the same 8-task cycle with tiny budgets (about a minute)
	$(PY) -m safecrl experiment=quickstart $(ARGS)

test: install
	$(PY) -m pytest -q

clean:
	rm -rf outputs multirun .pytest_cache
