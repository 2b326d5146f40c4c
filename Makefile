# RFL-HIL: `make demo` runs the main job, `make test` the tests. Both set up .venv when needed.
PYTHON ?= $(shell command -v python3.11 || command -v python3)
# The ROS 2 distribution (docs/distributions.md): kilted in .venv, the default; jazzy in
# .venv-jazzy, from requirements-ros-$(ROS_DISTRO).txt and the shared requirements-common.txt
# (requirements.txt is kilted's two together, for pip and other tools).
ROS_DISTRO ?= kilted
DISTROS := $(patsubst requirements-ros-%.txt,%,$(wildcard requirements-ros-*.txt))
$(if $(filter $(ROS_DISTRO),$(DISTROS)),,$(error ROS_DISTRO=$(ROS_DISTRO) is not supported: choose one of $(DISTROS)))
# rclpy's release names the distribution in the bags (ROS_DISTRO is for make alone)
unexport ROS_DISTRO
VENV := $(if $(filter kilted,$(ROS_DISTRO)),.venv,.venv-$(ROS_DISTRO))
BIN := $(VENV)/bin
STAMP := $(VENV)/.rfl-installed
PACKAGES := src/rfl_plant_sim src/rfl_reference src/rfl_inverse_controller src/rfl_msgs_tools
# pytest-xdist workers of `make test`, each test graph on a free ROS domain of its own: one more
# than the cores, since graph tests spend part of their time waiting on their node processes.
TEST_WORKERS ?= $(shell echo $$(( $$(nproc 2>/dev/null || echo 2) + 1 )))

.PHONY: setup demo test bench clean

setup: $(STAMP)

$(STAMP): requirements-common.txt requirements-ros-$(ROS_DISTRO).txt $(addsuffix /setup.py,$(PACKAGES)) $(addsuffix /package.xml,$(PACKAGES))
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -r requirements-ros-$(ROS_DISTRO).txt -r requirements-common.txt
	$(BIN)/python -m pip install --quiet --no-deps $(addprefix -e ,$(PACKAGES))
	touch $(STAMP)

# Both byte-compile the sources first, once for every process they start (the environment may
# set PYTHONDONTWRITEBYTECODE, and then each process would compile the packages again).
demo: $(STAMP)
	$(BIN)/python -m compileall -q -j 0 src
	$(BIN)/rfl demo --out results/demo

test: $(STAMP)
	$(BIN)/python -m compileall -q -j 0 src
	$(BIN)/ruff check src tests bench
	$(BIN)/python -m pytest -n $(TEST_WORKERS) --dist loadgroup

clean:
	rm -rf results build install log .pytest_cache
