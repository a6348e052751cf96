# Two commands for a newcomer: `make demo` (the main job) and `make test` (the suite).
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo test lint bench figures clean

$(STAMP): pyproject.toml
	test -d $(VENV) || $(PY) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	# torch first, pinned: stable-baselines3 needs it and an unpinned torch pulls a CUDA build
	$(BIN)/pip install --quiet torch==2.13.0
	$(BIN)/pip install --quiet -e '.[dev]'
	touch $(STAMP)

demo: $(STAMP)
	$(BIN)/ventricle demo --out out

test: $(STAMP)
	MUJOCO_GL=egl $(BIN)/python -m pytest -q

lint: $(STAMP)
	$(BIN)/ruff check .

bench: $(STAMP)
	MUJOCO_GL=egl $(BIN)/ventricle bench

figures: $(STAMP)
	$(BIN)/ventricle figures --out out/figures

clean:
	rm -rf $(VENV) out .pytest_cache
