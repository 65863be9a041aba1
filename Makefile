# mrig_sim developer entry points. Quick start: `make demo`, `make test`.
#
#   make setup   create .venv (if missing), install requirements + this package (editable),
#                and warm numba's cache of the compiled kernels (python -m mrig_sim.dynamics.warm)
#   make demo    run the main job ($(DEMO_CMD)) in a loopback-only network namespace
#   make test    ruff + the whole pytest suite in a loopback-only network namespace
#   make lint    ruff check .
#   make bench   run bench/bench_*.py (each in a loopback-only network namespace)
#   make bench-peer  create bench/.venv-peer with x-io's imusim (the speed benchmark's peer)
#   make params-yaml  regenerate config/default.yaml from the schema (mrig-sim params --yaml)
#   make clean   remove build products and caches (keeps .venv); `make distclean` also .venv

SHELL := /bin/bash
.DEFAULT_GOAL := help

# The ros-jazzy-* wheels are built for CPython 3.11: prefer it when present.
PYTHON ?= $(shell command -v python3.11 2>/dev/null || command -v python3)
VENV ?= .venv
VBIN := $(VENV)/bin
PIP := $(VBIN)/python -m pip --disable-pip-version-check
STAMP := $(VENV)/.mrig_sim-setup.stamp
NETNS := tools/netns_run.sh

# The main job of `make demo`; change it here (or `make demo DEMO_CMD='...'`).
DEMO_CMD ?= tools/demo.sh

.PHONY: help setup share-links demo test lint bench bench-peer clean distclean params-yaml

help:
	@sed -n 's/^#   make /make /p' $(firstword $(MAKEFILE_LIST))

setup: $(STAMP) share-links
	@$(VBIN)/python -m mrig_sim.dynamics.warm

# Re-run pip only when the requirements or the packaging files change.
$(STAMP): requirements.txt requirements-dev.txt setup.py setup.cfg package.xml
	@if [ ! -x $(VBIN)/python ]; then \
	    echo "setup: creating $(VENV) with $(PYTHON) ($$($(PYTHON) --version 2>&1))"; \
	    $(PYTHON) -m venv $(VENV); \
	fi
	$(PIP) install -q -r requirements-dev.txt
	$(PIP) install -q -e .
	@touch $@

# `pip install -e .` does not install data_files, so ament_index_python would not find
# mrig_sim in the venv prefix. Link the share/ files into $(VENV)/share (cheap; every run, so
# new config/*.yaml files show up). A later `pip install .` replaces the links with copies.
share-links: $(STAMP)
	@mkdir -p $(VENV)/share/ament_index/resource_index/packages $(VENV)/share/mrig_sim/config
	@touch $(VENV)/share/ament_index/resource_index/packages/mrig_sim
	@ln -sfn $(CURDIR)/package.xml $(VENV)/share/mrig_sim/package.xml
	@find $(VENV)/share/mrig_sim/config -maxdepth 1 -xtype l -delete
	@for f in config/*.yaml; do \
	    if [ -e "$$f" ]; then ln -sfn $(CURDIR)/$$f $(VENV)/share/mrig_sim/config/; fi; \
	done
	@mkdir -p $(VENV)/share/mrig_sim/launch
	@find $(VENV)/share/mrig_sim/launch -maxdepth 1 -xtype l -delete
	@for f in launch/*.launch.*; do \
	    if [ -e "$$f" ]; then ln -sfn $(CURDIR)/$$f $(VENV)/share/mrig_sim/launch/; fi; \
	done

# After a schema change (new parameters): config/default.yaml is the generated params file.
params-yaml: setup
	$(VBIN)/mrig-sim params --yaml > config/default.yaml

demo: setup
	$(NETNS) $(DEMO_CMD)

test: setup
	tools/run_tests.sh

lint: setup
	$(VBIN)/ruff check .

# The peer of bench/bench_speed.py lives in its own venv: mrig_sim never depends on it.
PEER_VENV := bench/.venv-peer
$(PEER_VENV)/.stamp:
	$(PYTHON) -m venv $(PEER_VENV)
	$(PEER_VENV)/bin/python -m pip --disable-pip-version-check install -q imusim numpy scipy matplotlib
	@touch $@

bench-peer: $(PEER_VENV)/.stamp

bench: setup bench-peer
	@shopt -s nullglob; scripts=(bench/bench_*.py); \
	if [ $${#scripts[@]} -eq 0 ]; then echo "bench: no bench/*.py scripts"; exit 0; fi; \
	for f in "$${scripts[@]}"; do \
	    echo "== $$f"; \
	    $(NETNS) $(VBIN)/python "$$f" || exit 1; \
	done

clean:
	rm -rf build install log .pytest_cache .ruff_cache *.egg-info
	find . -path ./$(VENV) -prune -o -name __pycache__ -type d -prune -exec rm -rf {} +

distclean: clean
	rm -rf $(VENV) $(PEER_VENV)
