# Entry points. Every target bootstraps .venv from the pinned requirements on a fresh machine
# that has nothing but Python 3.11 (and make).
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
PKGS   := $(sort $(dir $(wildcard src/*/setup.py)))
export OPENBLAS_NUM_THREADS ?= 1

.PHONY: setup setup-train demo test bench experiments colcon clean

setup: $(VENV)/.interfaces
setup-train: $(VENV)/.train

$(VENV)/.core: requirements.txt $(wildcard src/*/setup.py)
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --disable-pip-version-check pip==25.3
	$(BIN)/pip install -q --disable-pip-version-check -r requirements.txt
	$(BIN)/pip install -q --disable-pip-version-check --no-deps --no-build-isolation $(addprefix -e ,$(PKGS))
	touch $@

# interface packages that are not on PyPI (tf2_msgs), built with the venv's rosidl into the venv
$(VENV)/.interfaces: $(VENV)/.core interfaces/build.sh $(wildcard interfaces/*/package.xml interfaces/*/CMakeLists.txt interfaces/*/msg/*.msg)
	bash interfaces/build.sh $(VENV)
	touch $@

$(VENV)/.train: requirements-train.txt $(VENV)/.interfaces
	$(BIN)/pip install -q --disable-pip-version-check -r requirements-train.txt
	touch $@

demo: $(VENV)/.interfaces
	$(BIN)/flight-experiment run headline --fresh --out bags --reports out/reports

# the suite runs on every core (pytest-xdist, a module per worker at a time), then the tests that judge
# wall-clock timing alone (collected from the files that mark some: collecting all takes ~8 s); ruff
# (ruff.toml) first, so a lint finding fails it before any test runs
test: $(VENV)/.train
	$(BIN)/ruff check .
	$(BIN)/python -m pytest tests -n auto --dist loadscope -m "not exclusive"
	$(BIN)/python -m pytest $$(grep -rl "mark.exclusive" tests) -m exclusive

bench: $(VENV)/.train
	for b in bench/bench_*.py; do echo "== $$b"; $(BIN)/python $$b || exit 1; done

experiments: $(VENV)/.interfaces
	$(BIN)/flight-experiment run all --out bags --reports reports

colcon: $(VENV)/.interfaces
	cd ros2_ws && ../$(BIN)/colcon build --symlink-install
	@echo "executables: ros2_ws/install/<pkg>/lib/<pkg>/"

clean:
	rm -rf $(VENV) ros2_ws/build ros2_ws/install ros2_ws/log
