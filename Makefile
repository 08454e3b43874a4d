# HIVE-torch. `make demo` runs the main job on a small default; `make test` runs the tests.
PY := .venv/bin/python
STAMP := .venv/.installed

.PHONY: setup test test-slow test-learning bench bench-table bench-train train train-hive train-hive-lstm \
	train-mlp ablate-pooling render demo clean

setup: $(STAMP)

# torch is pinned and installed first: the CPU build of 2.13.0 lies on this machine's disk,
# and letting another package pull an unpinned torch would download a multi-GB CUDA build.
$(STAMP): pyproject.toml
	python3 -m venv .venv
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q torch==2.13.0
	$(PY) -m pip install -q -e .
	touch $(STAMP)

test: $(STAMP)
	$(PY) -m pytest

test-slow: $(STAMP)
	$(PY) -m pytest -m slow

# The learning check alone: HIVE learns an easy level (no obstacles, goal near) in minutes.
test-learning: $(STAMP)
	$(PY) -m pytest -m slow tests/test_learning.py -s

# Benchmarks with timing on (pytest-benchmark), step and LiDAR alone.
bench: $(STAMP)
	$(PY) -m pytest tests/test_bench.py --benchmark-enable --benchmark-only -m "not slow"

# The README's throughput tables (compiled step; each line compiles once, cached after).
bench-table: $(STAMP)
	$(PY) scripts/bench_table.py --steps 30 --out results/bench_table.md

# The README's training-speed table (hive.py bench --train for each model).
bench-train: $(STAMP)
	$(PY) scripts/bench_train_table.py --worlds 1024 --iterations 2 --out results/bench_train.md

# The small default training run on the full-difficulty world (a few minutes); run it again
# to continue it, or raise ITERATIONS.
ITERATIONS ?= 30
train: $(STAMP)
	$(PY) hive.py train --run default --worlds 512 --iterations $(ITERATIONS) \
		$$([ -f logs/default/latest.pt ] && echo --resume)

# Issue 5's runs: the three models with 5 ants on the full world, one env-step budget
# (ITERS x 512 worlds x 32 steps), a goal-distance curriculum from 0.3, width 64, bf16.
# Each target continues its run if it has a checkpoint (logs/<run>/latest.pt).
ITERS ?= 2000
RUN_FLAGS = --ants 5 --worlds 512 --iterations $(ITERS) --width 64 --bf16 --seed 1 --curriculum.start 0.3
define train_run
	$(PY) hive.py train --run $(1) $(2) $(RUN_FLAGS) $$([ -f logs/$(1)/latest.pt ] && echo --resume)
endef

train-hive: $(STAMP)
	$(call train_run,hive,--model hive)

train-hive-lstm: $(STAMP)
	$(call train_run,hive-lstm,--model hive-lstm)

train-mlp: $(STAMP)
	$(call train_run,mlp,--model mlp)

# The pooling ablation: the non-recurrent model with each pooling, same budget.
ablate-pooling: $(STAMP)
	$(call train_run,pool-mean,--model hive --pooling mean)
	$(call train_run,pool-max,--model hive --pooling max)
	$(call train_run,pool-none,--model hive --pooling none)

render: $(STAMP)
	$(PY) hive.py render --seed 0 --out results/world.png --rays

# The main job on a small default: a rendered level and a short throughput run.
demo: $(STAMP)
	$(PY) hive.py render --seed 0 --out results/world.png --rays
	$(PY) hive.py render --seed 0 --steps 100 --out results/world_after_100_steps.png
	$(PY) hive.py bench --worlds 1024 --ants 5 --steps 50
	@echo "demo: drawings in results/world.png and results/world_after_100_steps.png"

clean:
	rm -rf .venv .pytest_cache .benchmarks
