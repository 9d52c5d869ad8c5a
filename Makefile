# nwnlib — the two set-up commands are `make reproduce` and `make test`.
# Both bootstrap everything on a fresh Debian/Ubuntu machine: system packages (as root, via
# apt-get, where missing), the virtual environment .venv from environment.lock, the package itself.

SHELL := /bin/bash
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
PY := $(BIN)/python
# Debian packages: MONA (ltlf2dfa's back end), graphviz (net/DFA drawings), EGL/Mesa (VMAS headless
# rendering), xvfb (interactive VMAS windows on a virtual screen).
SYSTEM_PACKAGES := mona graphviz libegl1 libegl-mesa0 libgl1-mesa-dri xvfb
SYSTEM_COMMANDS := mona dot xvfb-run
PYTEST_ARGS ?= -n 2 --dist loadfile
export DVC_NO_ANALYTICS := 1
# dvc stages and notebook kernels must find the environment's tools (papermill, python).
export PATH := $(abspath $(BIN)):$(PATH)

.PHONY: test reproduce check setup system-deps lint lock bench lab clean-notebooks readme-tables clean

test: setup lint
	$(BIN)/pytest $(PYTEST_ARGS)

# dvc repro, independent stages side by side (as many as the cores allow, each on its parameters'
# threads: the bytes of a one-at-a-time dvc repro), with the stages to run, [k/N] stage | elapsed |
# time left, and every fit's epochs (nwnlib.experiments.reproduce). REPRO_ARGS go to nwn reproduce:
# --plan (the schedule, run nothing), -j N (stages at a time; 1: one dvc repro), --root DIR, the
# rest to dvc repro (make reproduce REPRO_ARGS=--force). Interrupted, it puts back the committed
# files DVC had removed; run again, it resumes at the unfinished stages.
REPRO_ARGS ?=
reproduce: setup
	$(BIN)/nwn reproduce $(REPRO_ARGS)

# The claims check for artifact reviewers (nwnlib.experiments.check; docs/results.md, "Claims
# check"): Table I's monitor, mined-mission and team-detector columns, its low_level paper-model
# row and the published Dataset3 rows regenerated at params.yaml's scale into build/check (never
# figures/), one line per claim (committed, regenerated, pass/fail), exit 1 if one fails. CHECK_ARGS
# go to it: --list (the claims, their stages and minutes; run nothing), --claims NAME[,NAME] (names
# or kinds, e.g. --claims monitor_f1,mined_f1), --out DIR, --params FILE, --root DIR.
CHECK_ARGS ?=
check: setup
	$(BIN)/python -m nwnlib.experiments.check $(CHECK_ARGS)

setup: system-deps $(VENV)/.installed

# JupyterLab on notebooks/ with the project's environment as its kernel (python3 is .venv's).
# Notebooks opened here run at smoke scale and write under build/figures (their parameters
# cell says how to change either); LAB_ARGS adds options, e.g. LAB_ARGS="--no-browser --port 8899".
LAB_ARGS ?=
lab: setup
	$(BIN)/jupyter lab --notebook-dir=notebooks $$([ "$$(id -u)" = 0 ] && echo --allow-root) $(LAB_ARGS)

# Install the Debian packages whose command or library is missing. Not root or not apt: say which.
system-deps:
	@missing=""; \
	for c in $(SYSTEM_COMMANDS); do command -v $$c >/dev/null 2>&1 || missing="$$missing $$c"; done; \
	for lib in libEGL.so.1 libEGL_mesa.so.0; do ldconfig -p 2>/dev/null | grep -q "$$lib" || missing="$$missing $$lib"; done; \
	if [ -n "$$missing" ]; then \
	  if [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then \
	    echo "installing system packages (missing:$$missing): $(SYSTEM_PACKAGES)"; \
	    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends $(SYSTEM_PACKAGES) >/dev/null; \
	  else \
	    echo "error: missing$$missing; install the Debian/Ubuntu packages: $(SYSTEM_PACKAGES)" >&2; exit 1; \
	  fi; \
	fi

$(VENV)/bin/python:
	@$(PYTHON) -c 'import sys; assert sys.version_info >= (3, 11), "nwnlib needs Python >= 3.11, found " + sys.version'
	$(PYTHON) -m venv $(VENV)

$(VENV)/.installed: $(VENV)/bin/python environment.lock pyproject.toml
	$(BIN)/pip install -q -r environment.lock
	$(BIN)/pip install -q -e . --no-deps
	touch $@

lint: setup
	$(BIN)/ruff check .

# Regenerate environment.lock from requirements.in. The machine's pip.conf find-links/index lines
# are not written, and torch's local "+cpu" tag is dropped (that version exists only as a wheel file
# on this machine kind; `torch==2.13.0` resolves to it here).
lock: $(VENV)/bin/python
	$(BIN)/pip install -q pip-tools
	$(BIN)/pip-compile --quiet --strip-extras --no-emit-index-url --no-emit-find-links \
	  --output-file environment.lock requirements.in
	sed -i -e 's/^torch==\([0-9.]*\)+cpu$$/torch==\1/' environment.lock
	@! grep -nE '^(--|-f |-i )' environment.lock

bench: setup
	@for b in benchmarks/bench_*.py; do echo "== $$b"; $(PY) $$b || exit 1; done

# Commit notebooks clean: outputs kept only in the cells nbval checks (# NBVAL_CHECK_OUTPUT).
clean-notebooks: setup
	$(PY) scripts/clean_notebooks.py --execute notebooks/*.ipynb

# Copy the committed tables (figures/NAME.md) into the <!-- table:NAME --> blocks of the README
# and of docs/*.md.
readme-tables: setup
	@for f in README.md docs/*.md; do $(PY) -c 'import sys; from nwnlib.experiments.report import readme_sync; print(sys.argv[1], "refreshed:", readme_sync(sys.argv[1], "figures") or "nothing")' $$f; done

clean:
	rm -rf build .pytest_cache .ruff_cache .hypothesis
