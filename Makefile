# The README's two commands:   make test   (set up, then the whole test suite)
#                              make run    (set up, then the main job)
# `make setup` alone builds the environment (.venv, messages, package); it is idempotent.

VENV        ?= $(CURDIR)/.venv
PY          := $(VENV)/bin/python
PYTEST_ARGS ?=

# DDS stays on this machine, on a project domain; override on the command line or environment.
export ROS_AUTOMATIC_DISCOVERY_RANGE ?= LOCALHOST
export ROS_DOMAIN_ID ?= 42
export VENV

# The main job: one CLI command (swap for the real graph here when it exists).
RUN_CMD ?= selftest

.PHONY: setup test run lock clean distclean

setup:
	@bash scripts/setup_env.sh

test: setup
	LOADCARRIAGE_REQUIRE_ROS=1 $(PY) -m pytest $(PYTEST_ARGS)

run: setup
	$(VENV)/bin/loadcarriage $(RUN_CMD)

# Rewrite requirements.lock from the current venv (after changing a pin in requirements.txt).
lock: setup
	@{ echo "# Full resolved environment (pip freeze of a venv built from requirements.txt), used as pip"; \
	   echo "# constraints by scripts/setup_env.sh so every machine gets the same versions. Regenerate: make lock"; \
	   $(PY) -m pip freeze --exclude loadcarriage_ros --exclude setuptools --exclude pip; } > requirements.lock
	@echo "requirements.lock: $$(grep -vc '^#' requirements.lock) packages"

clean:
	rm -rf build .pytest_cache .hypothesis

distclean: clean
	rm -rf $(VENV) loadcarriage_ros.egg-info
