# hexdoor developer entry points. `make setup` is idempotent and fast once stamped.

VENV   ?= .venv
PY     := $(VENV)/bin/python
MUJOCO_GL = osmesa

.PHONY: setup demo test test-quick test-slow lint bench results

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

# docs/results.md from fresh runs (about 1.5 h on 2 cores): the eight runs it reports, then the
# report.  A run whose folder holds its settings already is resumed (--resume keeps the episodes it
# finished), so an interrupted `make results` goes on.
RESULTS := out/results
EVAL    := MUJOCO_GL=$(MUJOCO_GL) $(PY) -m eval.cli eval --policy expert --workers 2 --no-progress
resume   = $(if $(wildcard $(RESULTS)/$(1)/eval_settings.json),--resume)
results: setup
	$(EVAL) $(call resume,paper100) --suite paper --episodes 100 --seed 1000 --out $(RESULTS)/paper100 --no-figures
	$(EVAL) $(call resume,blocked20) --suite blocked --episodes 20 --seed 2000 --out $(RESULTS)/blocked20
	$(EVAL) $(call resume,wide100) --suite wide --episodes 100 --seed 3000 --out $(RESULTS)/wide100
	$(EVAL) $(call resume,locate_handle10) --env HexDoorLocateHandle-v0 --suite paper --episodes 10 --seed 5000 --out $(RESULTS)/locate_handle10
	$(EVAL) $(call resume,broad24) --suite broad --episodes 24 --seed 0 --out $(RESULTS)/broad24
	$(EVAL) $(call resume,envelope100) --suite envelope --episodes 100 --seed 0 --out $(RESULTS)/envelope100
	$(EVAL) $(call resume,pull40) --suite pull --episodes 40 --seed 0 --out $(RESULTS)/pull40
	$(EVAL) $(call resume,mixed40) --suite mixed --episodes 40 --seed 0 --out $(RESULTS)/mixed40
	$(PY) -m eval.cli report $(addprefix $(RESULTS)/,paper100 blocked20 wide100 locate_handle10 broad24 envelope100 pull40 mixed40) --out docs/results.md
