# minjerk: `make demo` runs the main job, `make test` passes the tests.
# Both bootstrap what is missing (venv, pinned wheels, the wheels' CMake
# fix-up, colcon build) and are quick when everything is up to date.
SHELL := /bin/bash
PYTHON ?= python3.11
VENV := .venv
REQ_STAMP := $(VENV)/.requirements-stamp
BUILD_STAMP := install/.minjerk-build-stamp
SOURCES := $(shell find src tests config -type f -not -path '*/__pycache__/*' -not -name '*.pyc' 2>/dev/null)
ENV := source scripts/env.sh &&

# The one rule: every process that starts rclpy keeps DDS discovery on loopback.
export ROS_AUTOMATIC_DISCOVERY_RANGE := LOCALHOST
export FASTRTPS_DEFAULT_PROFILES_FILE := $(CURDIR)/config/fastdds_localhost.xml

.PHONY: setup build test demo bench reproduce-full clean distclean

setup: $(BUILD_STAMP)

$(REQ_STAMP): requirements.txt scripts/fix_wheel_cmake.py
	test -x $(VENV)/bin/python || $(PYTHON) -m venv $(VENV)
	$(VENV)/bin/python -m pip install --quiet --disable-pip-version-check -r requirements.txt
	$(VENV)/bin/python scripts/fix_wheel_cmake.py
	touch $(VENV)/COLCON_IGNORE $@

$(BUILD_STAMP): $(REQ_STAMP) $(SOURCES)
	$(ENV) colcon build --symlink-install --base-paths src tests --event-handlers console_cohesion- summary+
	touch $@

build: $(BUILD_STAMP)

test: setup
	scripts/run_tests.sh

demo: setup
	./minjerk reproduce

bench: setup
	$(ENV) python bench/run_all.py

clean:
	rm -rf build install log

distclean: clean
	rm -rf $(VENV) results
