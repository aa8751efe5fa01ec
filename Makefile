# mc-sim developer commands. The README documents `make run` and `make test`;
# both build what they need from scratch (venv, then the six packages).
#
#   make venv     .venv from requirements.txt (skipped while up to date)
#   make colcon   .venv-colcon from requirements-colcon.txt (colcon, for the colcon build test)
#   make install  non-editable install of src/* into .venv (when src/ changed)
#   make run      run a scenario:  make run SCENARIO=config/scenarios/x.yaml
#   make test     pytest:          make test PYTEST_ARGS="-k bag -x"
#   make bench    benchmarks/bench_engine.py, bench_coupling.py, bench_graph.py (MC5 and lathe)
#   make clean    build artifacts and the install stamp (distclean: also .venv)

SHELL := /bin/bash
.DEFAULT_GOAL := test

PYTHON ?= $(shell command -v python3.11 || command -v python3)
VENV := .venv
VPY := $(VENV)/bin/python
PACKAGES := mc_sim_core mc_sim_nc mc_sim_drives mc_sim_process mc_sim_diag mc_sim_bringup
SCENARIO ?= config/scenarios/example1.yaml
PYTEST_ARGS ?=
BENCH_ARGS ?=

# Keep ROS 2 discovery on this host, in domain 77 unless the caller picked one.
ROS_ENV := ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST ROS_DOMAIN_ID=$${ROS_DOMAIN_ID:-77}

# Stamps live inside .venv, so deleting .venv invalidates them.
VENV_STAMP := $(VENV)/.stamp-requirements
COLCON_VENV := .venv-colcon
COLCON_STAMP := $(COLCON_VENV)/.stamp-requirements
INSTALL_STAMP := $(VENV)/.stamp-install

# Everything the installed packages are built from: the shared setup helper
# and each package's files and folders (a folder's mtime changes when a file
# is added or removed), minus tests and build output.
PKG_INPUTS := src/setup_common.py $(shell find src -mindepth 2 \( -name build -o -name '*.egg-info' \
	-o -name __pycache__ -o -name test \) -prune -o -print) $(shell find config -name '*.yaml')

.PHONY: venv colcon install run test bench clean distclean

venv: $(VENV_STAMP)

$(VENV_STAMP): requirements.txt
	test -x $(VPY) || $(PYTHON) -m venv $(VENV)
	$(VPY) -m pip install -r requirements.txt
	touch $@

colcon: $(COLCON_STAMP)

$(COLCON_STAMP): requirements-colcon.txt
	test -x $(COLCON_VENV)/bin/python || $(PYTHON) -m venv $(COLCON_VENV)
	$(COLCON_VENV)/bin/python -m pip install -r requirements-colcon.txt
	touch $@

install: $(INSTALL_STAMP)

# In-tree builds reuse src/<pkg>/build/lib, which would keep deleted modules:
# drop it first.
$(INSTALL_STAMP): $(VENV_STAMP) $(PKG_INPUTS)
	rm -rf $(foreach p,$(PACKAGES),src/$(p)/build)
	$(VPY) -m pip install --no-deps --no-build-isolation --force-reinstall \
		$(foreach p,$(PACKAGES),./src/$(p))
	touch $@

run: install
	$(ROS_ENV) $(VENV)/bin/mc-sim run $(SCENARIO)

test: install colcon
	$(ROS_ENV) MC_SIM_COLCON=$(CURDIR)/$(COLCON_VENV)/bin/colcon $(VPY) -m pytest $(PYTEST_ARGS)

bench: install
	$(ROS_ENV) $(VPY) benchmarks/bench_engine.py $(BENCH_ARGS)
	$(ROS_ENV) $(VPY) benchmarks/bench_coupling.py
	$(ROS_ENV) $(VPY) benchmarks/bench_graph.py --scenario example1 --scenario lathe_b8

clean:
	rm -rf $(foreach p,$(PACKAGES),src/$(p)/build src/$(p)/$(p).egg-info) \
		build install log .pytest_cache $(INSTALL_STAMP)
	find src test benchmarks -name __pycache__ -type d -prune -exec rm -rf {} + 2>/dev/null || true

distclean: clean
	rm -rf $(VENV) $(COLCON_VENV)
