# Two commands for a newcomer: `make demo` (the main job) and `make test` (the suite).
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
# a second venv at the dependency floors (constraints/floors.txt), for `make test-floors`
FLOORS := .venv-floors
FLOORS_STAMP := $(FLOORS)/.installed

.PHONY: demo test test-floors lint bench figures dist clean

# torch first, pinned: stable-baselines3 needs it and an unpinned torch pulls a CUDA build;
# then the project with the exact versions it was tested with
$(STAMP): pyproject.toml constraints/tested.txt
	test -d $(VENV) || $(PY) -m venv $(VENV)
	$(BIN)/pip install --quiet -c constraints/tested.txt --upgrade pip
	$(BIN)/pip install --quiet torch==2.13.0
	$(BIN)/pip install --quiet -c constraints/tested.txt -e '.[dev]'
	touch $(STAMP)

# made anew whenever the floors change, so nothing newer is left over from an earlier install
$(FLOORS_STAMP): pyproject.toml constraints/floors.txt
	rm -rf $(FLOORS)
	$(PY) -m venv $(FLOORS)
	$(FLOORS)/bin/pip install --quiet --upgrade pip
	$(FLOORS)/bin/pip install --quiet torch==2.13.0
	$(FLOORS)/bin/pip install --quiet -c constraints/floors.txt -e '.[dev]'
	touch $(FLOORS_STAMP)

demo: $(STAMP)
	$(BIN)/ventricle demo --out out --mkdir

test: $(STAMP)
	MUJOCO_GL=egl $(BIN)/python -m pytest -q

# the fast suite at the lowest versions pyproject.toml allows
test-floors: $(FLOORS_STAMP)
	MUJOCO_GL=egl $(FLOORS)/bin/python -m pytest -q -m "not slow"

lint: $(STAMP)
	$(BIN)/ruff check .

bench: $(STAMP)
	MUJOCO_GL=egl $(BIN)/ventricle bench

figures: $(STAMP)
	$(BIN)/ventricle figures --out out/figures --mkdir

# the sdist and the wheel in dist/ (.ci/run checks that the build prints no warnings)
dist: $(STAMP)
	rm -rf dist
	$(BIN)/python -m build

clean:
	rm -rf $(VENV) $(FLOORS) out dist build .pytest_cache
