# ftop: build, install and test everything inside a local virtual environment (.venv).
#
#   make test      venv + messages + package install + lint + pytest (what CI runs)
#   make demo      fly a whole monitoring mission over MAVLink and report on it (ftop_demo);
#                  AUTOPILOT=arducopter flies a real ArduCopter SITL, AUTOPILOT=px4 a real PX4
#                  SITL (SIH); ENDURANCE=S sorties of a battery of S s (landing, swap, rejoin;
#                  e.g. ENDURANCE=100 DEMO_ARGS="--scenario config/scenarios/demo_sorties.yaml");
#                  DEMO_ARGS="..." for more
#   make venv      .venv with the pinned wheels of requirements-dev.txt
#   make msgs      build and install msg_defs/ (ament_cmake package ftop_msgs) into .venv
#   make install   pip install this package (ftop_core + ftop_ros, non-editable) into .venv
#   make lint      ruff check
#   make mutation  mutation testing of the safety modules (mutmut; opt-in, 40 min+ on 2 cores)
#   make pytest    pytest only (PYTEST_ARGS="-k name" to select)
#   make clean     remove .venv and build leftovers
#
# Each step leaves a stamp under .venv/.stamps, so a second `make test` only re-runs what
# changed (and always lint + pytest). The venv is itself the ament/CMake prefix: ftop_msgs is
# installed into it once, and nothing needs sourcing at run time.

PYTHON ?= python3
VENV := .venv
VENV_ABS := $(abspath $(VENV))
PY := $(VENV)/bin/python
STAMPS := $(VENV)/.stamps
BUILD := $(VENV)/.build
PIP_FLAGS := --disable-pip-version-check --progress-bar off

LINT_PATHS := ftop_core ftop_ros tests benchmarks setup.py
TEST_PATHS := tests
PYTEST_ARGS ?=

# Inputs of the steps. Directories are listed too, so that deleting a file re-runs the step.
REQUIREMENTS := $(wildcard requirements*.txt)
MSG_SOURCES := $(shell find msg_defs -not -name '*~' 2>/dev/null)
PKG_DIRS := $(wildcard ftop_core ftop_ros config launch resource)
PKG_SOURCES := package.xml setup.py setup.cfg \
	$(shell find $(PKG_DIRS) -not -path '*/__pycache__*' -not -name '*.pyc' 2>/dev/null)

.PHONY: all test demo venv msgs install lint pytest clean lock mutation
.DELETE_ON_ERROR:

all: test

# Lint and pytest both run; the target fails if either does.
test: install
	@status=0; \
	$(MAKE) --no-print-directory lint || status=1; \
	$(MAKE) --no-print-directory pytest || status=1; \
	if [ $$status -ne 0 ]; then echo "make test: FAILED (see lint and pytest output above)"; fi; \
	exit $$status

# PYTHONSAFEPATH: `python -m` must not put the repository on sys.path, so that the tests import
# the installed package (keep tests/ without __init__.py for the same reason). The tests run in
# a private network namespace with only loopback where the machine allows it
# (tests/in_private_netns.sh; FTOP_NO_NETNS=1 turns that off).
# tests/run_lanes.sh runs three lanes concurrently, each in its own network namespace: the
# real-autopilot flights, the other real-time tests (nice 10), and the computation (nice 19) (one lane
# where namespaces are not available, or with FTOP_TEST_LANES=1).
pytest: install
	@echo "== pytest"
	PYTHONSAFEPATH=1 tests/run_lanes.sh $(PY) -p no:cacheprovider $(PYTEST_ARGS) $(TEST_PATHS)

# The demo sets up what is missing (venv, messages, package), then flies (about 3 minutes).
AUTOPILOT ?= sitl_vehicle
DEMO_ARGS ?=
ENDURANCE ?= 0
demo: install
	$(VENV)/bin/ftop_demo --autopilot $(AUTOPILOT) --endurance $(ENDURANCE) $(DEMO_ARGS)

venv: $(STAMPS)/venv
msgs: $(STAMPS)/msgs
install: $(STAMPS)/install

$(STAMPS)/venv: $(REQUIREMENTS)
	@echo "== venv: $(VENV) with requirements-dev.txt (pinned by requirements-lock.txt)"
	@$(PYTHON) -c 'import sys; v = sys.version_info[:2]; \
		sys.exit(0 if (3, 10) <= v <= (3, 13) else \
		"ROS 2 Jazzy wheels exist for CPython 3.10-3.13, not %d.%d; set PYTHON=python3.X" % v)'
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install $(PIP_FLAGS) -r requirements-dev.txt -c requirements-lock.txt
	@mkdir -p $(STAMPS)
	@touch $@

# ftop_msgs, built with plain CMake against the venv prefix and installed into it. The build
# tree lives inside the venv, so re-creating the venv also rebuilds from scratch.
$(STAMPS)/msgs: $(STAMPS)/venv $(MSG_SOURCES)
	@echo "== msgs: ftop_msgs into $(VENV)"
	@mkdir -p $(BUILD)
	PATH="$(VENV_ABS)/bin:$$PATH" AMENT_PREFIX_PATH="$(VENV_ABS)" \
		cmake -S msg_defs -B $(BUILD)/ftop_msgs -G Ninja \
		-DCMAKE_PREFIX_PATH="$(VENV_ABS)" -DCMAKE_INSTALL_PREFIX="$(VENV_ABS)" \
		-DPython3_EXECUTABLE="$(VENV_ABS)/bin/python" -DBUILD_TESTING=OFF \
		-DCMAKE_BUILD_TYPE=Release > $(BUILD)/ftop_msgs-configure.log 2>&1 \
		|| { cat $(BUILD)/ftop_msgs-configure.log; exit 1; }
	PATH="$(VENV_ABS)/bin:$$PATH" cmake --build $(BUILD)/ftop_msgs
	PATH="$(VENV_ABS)/bin:$$PATH" cmake --install $(BUILD)/ftop_msgs > /dev/null
	@touch $@

# Non-editable install (an editable one drops data_files, so the ament share directory would be
# missing). Built from a copy of the sources so that setuptools' build/ and *.egg-info stay out
# of the work tree. Wheels ignore setup.cfg's [install] section: scripts land in .venv/bin.
$(STAMPS)/install: $(STAMPS)/msgs $(PKG_SOURCES)
	@echo "== install: ftop_ros (ftop_core + ftop_ros) into $(VENV)"
	rm -rf $(BUILD)/stage && mkdir -p $(BUILD)/stage
	cp -R package.xml setup.py setup.cfg $(PKG_DIRS) $(BUILD)/stage/
	$(PY) -m pip install $(PIP_FLAGS) --quiet --no-deps --no-build-isolation --force-reinstall \
		$(BUILD)/stage
	test -x $(VENV)/bin/ftop
	test -f $(VENV)/share/ftop_ros/package.xml
	test -f $(VENV)/share/ament_index/resource_index/packages/ftop_ros
	@touch $@

# Mutation testing (benchmarks/mutation.py): not part of `make test`. The tool comes from
# requirements-mutation.txt (pinned by requirements-lock.txt); MUTATION_ARGS="--only limits".
MUTATION_ARGS ?=
mutation: $(STAMPS)/mutation-tools $(STAMPS)/install
	nice -n 19 $(PY) benchmarks/mutation.py $(MUTATION_ARGS)

$(STAMPS)/mutation-tools: $(STAMPS)/venv requirements-mutation.txt
	$(PY) -m pip install $(PIP_FLAGS) -r requirements-mutation.txt -c requirements-lock.txt
	@touch $@

lint: $(STAMPS)/venv
	@echo "== ruff"
	$(VENV)/bin/ruff check $(wildcard $(LINT_PATHS))

# Re-resolve requirements-dev.txt (and requirements-mutation.txt) and rewrite the full pin list
# (needs the package index).
lock:
	rm -rf $(VENV)-lock && $(PYTHON) -m venv $(VENV)-lock
	$(VENV)-lock/bin/python -m pip install $(PIP_FLAGS) --quiet --dry-run --ignore-installed \
		--report $(VENV)-lock/report.json -r requirements-dev.txt -r requirements-mutation.txt
	{ echo "# Full resolved set of requirements-dev.txt and requirements-mutation.txt (make mutation), used as pip constraints by the Makefile."; \
	  echo "# Regenerate with \`make lock\` after changing a requirements file."; \
	  $(VENV)-lock/bin/python -c 'import json, sys; \
		r = json.load(open(sys.argv[1])); \
		print("\n".join(sorted((i["metadata"]["name"] + "==" + i["metadata"]["version"] \
		for i in r["install"]), key=str.lower)))' $(VENV)-lock/report.json; \
	} > requirements-lock.txt
	rm -rf $(VENV)-lock

clean:
	rm -rf $(VENV) $(VENV)-lock build *.egg-info
