# hexdoor developer entry points. `make setup` is idempotent and fast once stamped.

VENV   ?= .venv
PY     := $(VENV)/bin/python
MUJOCO_GL = osmesa

.PHONY: setup demo test test-quick test-slow lint bench

setup:
	bash scripts/setup_env.sh

demo: setup
	MUJOCO_GL=$(MUJOCO_GL) $(PY) -m eval.demo --out out/demo
	MUJOCO_GL=$(MUJOCO_GL) $(PY) -m eval.cli eval --policy expert --suite paper --episodes 4 --seed 0 \
		--workers 2 --out out/demo/expert --video

test: setup
	MUJOCO_GL=$(MUJOCO_GL) $(PY) -m pytest -n 2 -q -m 'not slow'

test-quick: setup
	MUJOCO_GL=$(MUJOCO_GL) $(PY) -m pytest -n 2 -q

test-slow: setup
	MUJOCO_GL=$(MUJOCO_GL) $(PY) -m pytest -n 2 -q -m slow

lint: setup
	$(PY) -m ruff check .
	$(PY) -m mypy

bench: setup
	MUJOCO_GL=$(MUJOCO_GL) $(PY) -m bench.run_all
