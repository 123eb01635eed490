# wifi-nmpc: every target bootstraps .venv from the pinned requirements when missing.
#   make demo   - the main job (the S2/S3 scenarios through the ROS graph, recorded, with a report)
#   make test   - the whole test suite (what CI runs)
#   make bench  - the benchmark scripts, printing their figures
#   make lint   - ruff and mypy (strict on all of src/, nodes included)

SHELL := /bin/bash
.SHELLFLAGS := -eu -o pipefail -c
PYTHON ?= python3
VENV := .venv
STAMP := $(VENV)/.bootstrap-stamp
PACKAGES := wifi_nmpc_common wifi6_link_emulator unicycle_sim wifi_mpc_controller wifi_nmpc_bringup
PACKAGE_FILES := $(foreach p,$(PACKAGES),src/$(p)/setup.py src/$(p)/setup.cfg src/$(p)/package.xml)
RUN := source ./env.sh &&
PYTEST_ARGS ?=

.PHONY: bootstrap demo test test-fast bench lint lock clean

bootstrap: $(STAMP)

$(STAMP): requirements.txt $(PACKAGE_FILES) $(wildcard src/*/config/*.yaml) $(wildcard src/*/scenarios/*.yaml)
	@test -x $(VENV)/bin/python || $(PYTHON) -m venv $(VENV)
	$(VENV)/bin/python -m pip install --quiet --disable-pip-version-check -r requirements.txt
	$(VENV)/bin/python -m pip install --quiet --disable-pip-version-check --no-deps --no-build-isolation --use-pep517 \
		$(foreach p,$(PACKAGES),-e src/$(p))
	@# the ament prefix that `ros2 run` and ament_index_python read (colcon, as on a ROS install)
	$(RUN) cd ros2_ws && colcon --log-base ../$(VENV)/colcon_log build --merge-install \
		--build-base ../$(VENV)/colcon_build --install-base ../$(VENV)/ros_prefix \
		--event-handlers console_direct- > ../$(VENV)/colcon_build.log 2>&1 \
		|| { cat ../$(VENV)/colcon_build.log; exit 1; }
	@touch $@

demo: $(STAMP)
	$(RUN) python scripts/demo.py

test: $(STAMP)
	$(RUN) python -m pytest $(PYTEST_ARGS)

test-fast: $(STAMP)
	$(RUN) python -m pytest -m "not slow" $(PYTEST_ARGS)

bench: $(STAMP)
	$(RUN) for script in scripts/bench_*.py; do echo "== $$script"; python "$$script"; done

lint: $(STAMP)
	$(RUN) ruff check . && ruff format --check . && mypy

lock:
	rm -rf build/lockvenv && $(PYTHON) -m venv build/lockvenv
	build/lockvenv/bin/pip install --quiet pip==24.3.1
	build/lockvenv/bin/pip install --quiet --dry-run --ignore-installed --report build/lock.json -r requirements.in
	build/lockvenv/bin/python scripts/lock_requirements.py build/lock.json requirements.in > requirements.txt

clean:
	rm -rf $(VENV) ros2_ws/build ros2_ws/install ros2_ws/log build
