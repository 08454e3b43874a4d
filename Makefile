# HIVE-torch. `make demo` runs the main job on a small default; `make test` runs the tests.
PY := .venv/bin/python
STAMP := .venv/.installed

.PHONY: setup test test-slow test-learning bench bench-table bench-train train train-hive train-hive-long train-hive-2h train-hive-2ep train-hive-2ep-2h train-hive-anneal train-hive-lstm-2h train-hive-lstm-2ep train-hive-lstm-2ep-cap10 train-hive-2ep-cap10 train-hive-2ep-path train-hive-2ep-w128 train-hive-2ep-lr1e-3 train-hive-2ep-g995 train-hive-2ep-lidar20 train-hive-2ep-block train-hive-2ep-discrete train-hive-2ep-discrete-plaincmd train-hive-2ep-discrete-leaky train-hive-2ep-discrete-leaky-lr1e-3 train-hive-2ep-discrete-leaky-lr1e-3-nopool train-hive-2ep-discrete-leaky-lr1e-3-seed2 train-hive-2ep-discrete-leaky-lr1e-3-nopool-seed2 train-hive-lstm-2ep-cap10-leaky-lr1e-3 train-hive-lstm-2ep-cap10-leaky-lr1e-3-seed2 train-hive-lstm-2ep-cap10-leaky-lr1e-3-seed3 train-hive-lstm-2ep-cap10-leaky train-hive-lstm-2ep-cap10-plain-lr1e-3 train-hive-lstm-2ep-cap10-plain-lr1e-3-seed2 train-hive-2ep-cap10-leaky-lr1e-3 train-hive-2ep-cap10-leaky-lr1e-3-seed2 train-hive-2ep-cap10-leaky-lr1e-3-long train-hive-2ep-cap10-leaky-lr1e-3-memory train-hive-2ep-cap10-leaky-lr1e-3-memory-seed2 train-hive-2ep-discrete-memory train-hive-lstm-2ep-discrete train-hive-2ep-discrete-nopool train-hive-2ep-discrete-seed2 train-hive-2ep-discrete-nopool-seed2 train-mlp-2ep-discrete train-mlp-2ep train-mlp-2ep-lr1e-3 train-hive-2ep-discrete-guided train-ft-guided train-ft-guided-move train-ft-control train-ft-memory train-ft-memory-guided train-ft-leaky-lr1e-4 eval-references eval-command probe-command train-hive-lstm \
	train-mlp train-hive-maxstd train-hive-lstm-maxstd train-hive-gamma train-hive-batch train-mlp-nocurriculum train-hive-path train-hive-block ablate-pooling ablate-pooling-seed2 ablate-pooling-live table-ablation-live table-ablation-leaky eval-actions save-run publish table team-size plots render demo clean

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

# The paper's experiments (README, "Results"): the three models with 5 ants on the full
# world, one env-step budget each (ITERS x 512 worlds x 32 steps), a level curriculum from
# stage 0.3, width 64, bf16. Each target continues its run where it stopped: from
# logs/<run>/latest.pt, or on a fresh clone from the copy `make save-run RUN=<run>` committed
# under results/runs/<run>/.
ITERS ?= 2000
SEED ?= 1
WORLDS ?= 512
CURRICULUM ?= 0.3
# RESUME_FLAGS go only to a resumed run: RESUME_FLAGS="--resume-bf16 False" continues a bf16 run
# in fp32 on a CPU without AVX-512 BF16 or AMX, where bf16 runs several times slower.
RESUME_FLAGS ?=
PRECISION ?= --bf16
WIDTH ?= 64
RUN_FLAGS = --ants 5 --worlds $(WORLDS) --iterations $(ITERS) --width $(WIDTH) $(PRECISION) --seed $(SEED) --curriculum.start $(CURRICULUM)
define train_run
	@if [ ! -f logs/$(1)/latest.pt ] && [ -f results/runs/$(1)/latest.pt ]; then \
		mkdir -p logs/$(1) && cp results/runs/$(1)/latest.pt results/runs/$(1)/metrics.jsonl logs/$(1)/ && \
		echo "continuing $(1) from results/runs/$(1)"; fi
	$(PY) hive.py train --run $(1) $(2) $(RUN_FLAGS) $$([ -f logs/$(1)/latest.pt ] && echo --resume $(RESUME_FLAGS))
endef

# A run carried on from another's committed checkpoint: $(1) starts as a copy of results/runs/$(2)
# (weights, optimizer, metrics, commands) unless it has begun already, in logs/ or results/runs/.
define start_from
	@if [ ! -f logs/$(1)/latest.pt ] && [ ! -f results/runs/$(1)/latest.pt ]; then \
		mkdir -p logs/$(1) && cp results/runs/$(2)/latest.pt results/runs/$(2)/metrics.jsonl \
		results/runs/$(2)/command.txt logs/$(1)/ && echo "$(1) starts from results/runs/$(2)"; fi
endef

train-hive: $(STAMP)
	$(call train_run,hive,--model hive)

# The non-recurrent run carried on past its 2,000 iterations (past the issue's 2 hours), to see
# what more env-steps buy: a copy of results/runs/hive at iteration 2,000, continued to ITERS.
train-hive-long: ITERS = 4000
train-hive-long: $(STAMP)
	$(call start_from,hive-long,hive)
	$(call train_run,hive-long,--model hive)

train-hive-lstm: $(STAMP)
	$(call train_run,hive-lstm,--model hive-lstm)

# The issue's 2 hours from scratch in fp32 (on a CPU without AVX-512 BF16 or AMX, fp32 is the
# fast precision), the action std capped at 1 so that it cannot run away: the non-recurrent
# model trains until 120 min of training wall time (summed over resumes) or 5,000 iterations
# (RESULTS.md, "The 2 hours from scratch"; 3,454 iterations, 56.6M env-steps on the AMD EPYC).
train-hive-2h: ITERS = 5000
train-hive-2h: PRECISION = --no-bf16
train-hive-2h: $(STAMP)
	$(call train_run,hive-2h,--model hive --max-std 1.0 --max-minutes 120)

# train-hive-2h for 100 minutes, with the std's cap lowered from 1 to 0.1 between 50% and 80%
# of them (log-linear, then held), so that the greedy means the protocol plays are what the last
# part of training acted by, and with a running weight average (RESULTS.md, "Greedy and sampled actions").
train-hive-anneal: ITERS = 5000
train-hive-anneal: PRECISION = --no-bf16
train-hive-anneal: $(STAMP)
	$(call train_run,hive-anneal,--model hive --max-std 1.0 --max-minutes 100 --ema 0.996 --anneal-std 0.1 --anneal-window 0.5 0.8)

# train-hive-2h for 100 minutes with 2 PPO epochs instead of 4 (half the update's cost per
# iteration, so more env-steps in the time), and a running weight average (RESULTS.md, "Two epochs").
train-hive-2ep: ITERS = 8000
train-hive-2ep: PRECISION = --no-bf16
train-hive-2ep: $(STAMP)
	$(call train_run,hive-2ep,--model hive --max-std 1.0 --max-minutes 100 --ema 0.996 --ppo.epochs 2)

# train-hive-2ep for the full 120 minutes in bf16 (the default precision, fast on a CPU with
# AVX-512 BF16 or AMX; on one without, pass PRECISION=--no-bf16) (RESULTS.md, "Two epochs for the full 2 hours").
train-hive-2ep-2h: ITERS = 12000
train-hive-2ep-2h: $(STAMP)
	$(call train_run,hive-2ep-2h,--model hive --max-std 1.0 --max-minutes 120 --ema 0.996 --ppo.epochs 2)

# The recurrent model's 2 hours from scratch in fp32, as train-hive-2h but with the std left
# free (capped, the recurrent model learned far more slowly: train-hive-lstm-maxstd) and a
# running weight average kept (--ema 0.996: a mean age of about 250 iterations), evaluated beside
# the final weights and the mean of the last 21 checkpoints (RESULTS.md, "The recurrent model's 2
# hours from scratch").
train-hive-lstm-2h: ITERS = 5000
train-hive-lstm-2h: PRECISION = --no-bf16
train-hive-lstm-2h: $(STAMP)
	$(call train_run,hive-lstm-2h,--model hive-lstm --max-minutes 120 --ema 0.996)

# train-hive-lstm-2h with 2 PPO epochs instead of 4, as train-hive-2ep did for the non-recurrent
# model (RESULTS.md, "Two epochs for the recurrent model": its free std ran away and the greedy policy collapsed).
train-hive-lstm-2ep: ITERS = 8000
train-hive-lstm-2ep: PRECISION = --no-bf16
train-hive-lstm-2ep: $(STAMP)
	$(call train_run,hive-lstm-2ep,--model hive-lstm --max-minutes 120 --ema 0.996 --ppo.epochs 2)

# train-hive-lstm-2ep with the action std capped at 10 instead of left free, between the cap of 1
# (train-hive-lstm-maxstd: learned far more slowly) and none (train-hive-lstm-2ep: the std ran
# away and the greedy policy collapsed) (RESULTS.md, "Two epochs for the recurrent model, std capped at 10").
train-hive-lstm-2ep-cap10: ITERS = 8000
train-hive-lstm-2ep-cap10: PRECISION = --no-bf16
train-hive-lstm-2ep-cap10: $(STAMP)
	$(call train_run,hive-lstm-2ep-cap10,--model hive-lstm --max-std 10.0 --max-minutes 120 --ema 0.996 --ppo.epochs 2)

# train-hive-2ep with the action std capped at 10 instead of 1, the cap that let the recurrent model
# meet its targets (train-hive-lstm-2ep-cap10), for the full 120 minutes in fp32 (RESULTS.md, "Two
# epochs for the non-recurrent model, std capped at 10").
train-hive-2ep-cap10: ITERS = 12000
train-hive-2ep-cap10: PRECISION = --no-bf16
train-hive-2ep-cap10: $(STAMP)
	$(call train_run,hive-2ep-cap10,--model hive --max-std 10.0 --max-minutes 120 --ema 0.996 --ppo.epochs 2)

# train-hive-2ep with the progress reward measured along the shortest path round the barriers
# (--sim.progress-distance path, as train-hive-path) instead of the paper's straight line, for the
# full 120 minutes in fp32: the blocked levels hold the 2-epoch runs' training success near 0.75,
# and the straight-line reward pays nothing for carrying the MacGuffin round a barrier; evaluation
# is unchanged (RESULTS.md, "Two epochs with the progress measured round the barriers").
train-hive-2ep-path: ITERS = 12000
train-hive-2ep-path: PRECISION = --no-bf16
train-hive-2ep-path: $(STAMP)
	$(call train_run,hive-2ep-path,--model hive --max-std 1.0 --max-minutes 120 --ema 0.996 --ppo.epochs 2 --sim.progress-distance path)

# train-hive-2ep at the paper's width, 128 (ours is 64 elsewhere), for 105 minutes in fp32: every
# 2-epoch run's training success levels off near 0.75 whatever its std cap, precision or env-steps,
# so is it the model's size? (RESULTS.md, "Two epochs at the paper's width").
train-hive-2ep-w128: ITERS = 12000
train-hive-2ep-w128: PRECISION = --no-bf16
train-hive-2ep-w128: WIDTH = 128
train-hive-2ep-w128: $(STAMP)
	$(call train_run,hive-2ep-w128,--model hive --max-std 1.0 --max-minutes 105 --ema 0.996 --ppo.epochs 2)

# train-hive-2ep with Adam's step size fixed at 1e-3 instead of adapted to the KL: the adaptive
# schedule held it at a median of 3e-3 to 1e-2 in every 2-epoch run, whose training success levels
# off near 0.75 (the original's is fixed at 1e-4); 100 minutes in fp32 as train-hive-2ep (RESULTS.md,
# "Two epochs with a fixed learning rate").
train-hive-2ep-lr1e-3: ITERS = 8000
train-hive-2ep-lr1e-3: PRECISION = --no-bf16
train-hive-2ep-lr1e-3: $(STAMP)
	$(call train_run,hive-2ep-lr1e-3,--model hive --max-std 1.0 --max-minutes 100 --ema 0.996 --ppo.epochs 2 --ppo.schedule fixed --ppo.learning-rate 1e-3)

# train-hive-2ep with the discount 0.995 instead of 0.99, between ours and the original's 0.998
# (train-hive-gamma: never reached the paper's levels under the 4-epoch recipe). The
# blocked levels hold every 2-epoch run near 0.75, and their failures end pushed against a barrier
# or a wall: a detour first costs straight-line progress that only pays back after it, which a
# discount of 0.99 (a horizon of about 100 steps) weighs against; 100 minutes in fp32 as
# train-hive-2ep (RESULTS.md, "Two epochs with the discount 0.995").
train-hive-2ep-g995: ITERS = 8000
train-hive-2ep-g995: PRECISION = --no-bf16
train-hive-2ep-g995: $(STAMP)
	$(call train_run,hive-2ep-g995,--model hive --max-std 1.0 --max-minutes 100 --ema 0.996 --ppo.epochs 2 --ppo.gamma 0.995)

# train-hive-2ep with LiDAR rays of 20 units instead of the paper's 10: the 2-epoch runs fail on
# blocked levels, pushing the MacGuffin into a barrier, more often the longer the barrier (up to
# 30 units), and from its middle a 10-unit ray sees neither end. A sensor change, so it is outside
# the paper's observation (evaluation keeps the trained range, on the paper's levels); the full
# 120 minutes in fp32 (RESULTS.md, "Two epochs with a 20-unit LiDAR").
train-hive-2ep-lidar20: ITERS = 12000
train-hive-2ep-lidar20: PRECISION = --no-bf16
train-hive-2ep-lidar20: $(STAMP)
	$(call train_run,hive-2ep-lidar20,--model hive --max-std 1.0 --max-minutes 120 --ema 0.996 --ppo.epochs 2 --sim.lidar-range 20)

# train-hive-2ep on levels where, half the time, the first barrier is drawn across the
# MacGuffin's straight line to the goal (--sim.blocking-barrier 0.5, as train-hive-block under
# the older recipe; the curriculum holds them back until the paper's levels): no change of
# recipe, sensor or reward moved the 2-epoch runs' blocked levels, so train on more of them.
# The full 120 minutes in fp32 (RESULTS.md, "Two epochs on more blocked levels").
train-hive-2ep-block: ITERS = 12000
train-hive-2ep-block: PRECISION = --no-bf16
train-hive-2ep-block: $(STAMP)
	$(call train_run,hive-2ep-block,--model hive --max-std 1.0 --max-minutes 120 --ema 0.996 --ppo.epochs 2 --sim.blocking-barrier 0.5)

# The best recipe's flags after the model's (the discrete-action runs below share them).
DISCRETE_RECIPE = --action-dist discrete --max-minutes 120 --ema 0.996 --ppo.epochs 2 --ppo.entropy-coef 0.001
# The leaky fixed-rate runs' flags (a leaky plain command, Adam's rate fixed at 1e-3) on that recipe:
# one definition for the leaky pairs and the pooling ablation built on them.
LEAKY_FLAGS = --model hive $(DISCRETE_RECIPE) --plain-command --command-negative-slope 0.01 --ppo.schedule fixed --ppo.learning-rate 1e-3
# The best recurrent recipe's flags (Gaussian actions, std capped at 10, a leaky plain command,
# Adam's rate fixed at 1e-3), shared by its recurrent seeds and its non-recurrent runs.
CAP10_LEAKY_FLAGS = --max-std 10.0 --max-minutes 120 --ema 0.996 --ppo.epochs 2 --plain-command --command-negative-slope 0.01 --ppo.schedule fixed --ppo.learning-rate 1e-3

# train-hive-2ep with the original's discrete actions (per ant 4 move amounts x 8 egocentric
# angles and 5 turns, three categoricals: --action-dist discrete, nets.distribution.AntCategorical)
# instead of the Gaussian. The Gaussian runs play 4-9 points better sampled than greedy, and the
# original trained and played with these buckets. The entropy bonus is 0.001, not 0.005: at its
# cap the Gaussian's entropy is constant, so the bonus stops acting on it, while on categoricals
# it always pulls toward uniform (a first try at 0.005 stayed near uniform, RESULTS.md). The full
# 120 minutes in fp32 (RESULTS.md, "Two epochs with the original's discrete actions").
train-hive-2ep-discrete: ITERS = 12000
train-hive-2ep-discrete: PRECISION = --no-bf16
train-hive-2ep-discrete: $(STAMP)
	$(call train_run,hive-2ep-discrete,--model hive $(DISCRETE_RECIPE))

# The best recipe with a command that cannot die: its refine ends in a bare Linear instead of
# LayerNorm + ReLU, whose output was exactly zero in most runs above (RESULTS.md, "The dead command").
# Refine's hidden ReLU then kept only 1-2 of its 64 units (RESULTS.md, "The constant command").
train-hive-2ep-discrete-plaincmd: ITERS = 12000
train-hive-2ep-discrete-plaincmd: PRECISION = --no-bf16
train-hive-2ep-discrete-plaincmd: $(STAMP)
	$(call train_run,hive-2ep-discrete-plaincmd,--model hive $(DISCRETE_RECIPE) --plain-command)

# The best recipe with a command that can neither die nor stay constant: --plain-command ends
# refine in a bare Linear, and a leak (LeakyReLU, slope 0.01) in refine's hidden layer keeps a
# gradient below zero, where that layer's ReLU died in 14 of 16 plain-command runs with pooling, so
# that the command was its last Linear's bias for every input (RESULTS.md, "The constant command").
# Stopped at iteration 130 (2.1M env-steps): the command's part of the ants' heads had shrunk to
# nothing by iteration 25 all the same, under the adapted rate (RESULTS.md, "A leaky command").
train-hive-2ep-discrete-leaky: ITERS = 12000
train-hive-2ep-discrete-leaky: PRECISION = --no-bf16
train-hive-2ep-discrete-leaky: $(STAMP)
	$(call train_run,hive-2ep-discrete-leaky,--model hive $(DISCRETE_RECIPE) --plain-command --command-negative-slope 0.01)

# train-hive-2ep-discrete-leaky with Adam's rate fixed at 1e-3 (as train-hive-2ep-lr1e-3, the one
# run whose command kept varying): with the adapted rate the leaky command's part of the ants' heads
# shrank from 0.13 of the own observation's spread at iteration 0 to 0.0005 by iteration 25; with
# the rate fixed it grew to 0.14 by iteration 1,000. 0.696 / 0.741 at 20.5M env-steps; 0.710 / 0.745
# at its 120 minutes (103.2M, over two sessions; RESULTS.md, "A leaky command", "Do the ants use the command?").
train-hive-2ep-discrete-leaky-lr1e-3: ITERS = 12000
train-hive-2ep-discrete-leaky-lr1e-3: PRECISION = --no-bf16
train-hive-2ep-discrete-leaky-lr1e-3: $(STAMP)
	$(call train_run,hive-2ep-discrete-leaky-lr1e-3,$(LEAKY_FLAGS))

# Its control: the same recipe with no pooling (each ant's refine its own, no team command), so that
# the leaky fixed-rate run's command is tested against no communication at one learning rate; run
# with ITERS=1251 (20.5M env-steps, 0.648 / 0.668; RESULTS.md, "A leaky command").
train-hive-2ep-discrete-leaky-lr1e-3-nopool: ITERS = 12000
train-hive-2ep-discrete-leaky-lr1e-3-nopool: PRECISION = --no-bf16
train-hive-2ep-discrete-leaky-lr1e-3-nopool: $(STAMP)
	$(call train_run,hive-2ep-discrete-leaky-lr1e-3-nopool,$(LEAKY_FLAGS) --pooling none)

# Does a fixed rate keep the recurrent hive mind open? train-hive-lstm-2ep-cap10 (the recurrent
# model that met the paper's targets with a shut hive mind: its LSTM's output to the ants below 1e-7)
# with the leaky plain command and Adam's rate fixed at 1e-3; a probe, read from the metrics'
# command_spread (RESULTS.md, "Do the ants use the command?").
train-hive-lstm-2ep-cap10-leaky-lr1e-3: ITERS = 12000
train-hive-lstm-2ep-cap10-leaky-lr1e-3: PRECISION = --no-bf16
train-hive-lstm-2ep-cap10-leaky-lr1e-3: $(STAMP)
	$(call train_run,hive-lstm-2ep-cap10-leaky-lr1e-3,--model hive-lstm $(CAP10_LEAKY_FLAGS))

# Its second seed (--seed 2), for the seed spread of the recurrent model with its hive mind open
# (RESULTS.md, "The recurrent hive mind kept open for 2 hours"); resumable across sessions from
# results/runs/ like every target here.
train-hive-lstm-2ep-cap10-leaky-lr1e-3-seed2: ITERS = 12000
train-hive-lstm-2ep-cap10-leaky-lr1e-3-seed2: PRECISION = --no-bf16
train-hive-lstm-2ep-cap10-leaky-lr1e-3-seed2: SEED = 2
train-hive-lstm-2ep-cap10-leaky-lr1e-3-seed2: $(STAMP)
	$(call train_run,hive-lstm-2ep-cap10-leaky-lr1e-3-seed2,--model hive-lstm $(CAP10_LEAKY_FLAGS))

# A third seed (--seed 3): seeds 1 and 2 lie 12 / 8 points apart (running averages), so one more
# says where in that spread the recipe falls (RESULTS.md, "A third seed of the open hive mind").
train-hive-lstm-2ep-cap10-leaky-lr1e-3-seed3: ITERS = 12000
train-hive-lstm-2ep-cap10-leaky-lr1e-3-seed3: PRECISION = --no-bf16
train-hive-lstm-2ep-cap10-leaky-lr1e-3-seed3: SEED = 3
train-hive-lstm-2ep-cap10-leaky-lr1e-3-seed3: $(STAMP)
	$(call train_run,hive-lstm-2ep-cap10-leaky-lr1e-3-seed3,--model hive-lstm $(CAP10_LEAKY_FLAGS))

# The ablation of the two changes that opened the recurrent hive mind, one at a time: the leaky
# plain command with rsl-rl's adapted rate (no fixed rate), and the fixed rate of 1e-3 with a
# plain command whose refine keeps its ReLUs (no leak). Each is a probe read from the metrics'
# command_spread and command_units_alive, stopped by hand and resumable to its 120 minutes
# (RESULTS.md, "Which change opens the hive mind"); the fixed-rate one was then trained to them
# (97.5M env-steps; RESULTS.md, "The fixed rate alone for 2 hours").
train-hive-lstm-2ep-cap10-leaky: ITERS = 12000
train-hive-lstm-2ep-cap10-leaky: PRECISION = --no-bf16
train-hive-lstm-2ep-cap10-leaky: $(STAMP)
	$(call train_run,hive-lstm-2ep-cap10-leaky,--model hive-lstm --max-std 10.0 --max-minutes 120 --ema 0.996 --ppo.epochs 2 --plain-command --command-negative-slope 0.01)

train-hive-lstm-2ep-cap10-plain-lr1e-3: ITERS = 12000
train-hive-lstm-2ep-cap10-plain-lr1e-3: PRECISION = --no-bf16
train-hive-lstm-2ep-cap10-plain-lr1e-3: $(STAMP)
	$(call train_run,hive-lstm-2ep-cap10-plain-lr1e-3,--model hive-lstm --max-std 10.0 --max-minutes 120 --ema 0.996 --ppo.epochs 2 --plain-command --ppo.schedule fixed --ppo.learning-rate 1e-3)

# Its second seed (--seed 2): the same initial weights as the leaky recipe's seed 2, whose hive
# mind opened late and whose team leaned on it little; does that come with the seed or the leak?
# (RESULTS.md, "The fixed rate alone for 2 hours").
train-hive-lstm-2ep-cap10-plain-lr1e-3-seed2: ITERS = 12000
train-hive-lstm-2ep-cap10-plain-lr1e-3-seed2: PRECISION = --no-bf16
train-hive-lstm-2ep-cap10-plain-lr1e-3-seed2: SEED = 2
train-hive-lstm-2ep-cap10-plain-lr1e-3-seed2: $(STAMP)
	$(call train_run,hive-lstm-2ep-cap10-plain-lr1e-3-seed2,--model hive-lstm --max-std 10.0 --max-minutes 120 --ema 0.996 --ppo.epochs 2 --plain-command --ppo.schedule fixed --ppo.learning-rate 1e-3)

# The best recurrent recipe (train-hive-lstm-2ep-cap10-leaky-lr1e-3: Gaussian actions, std capped
# at 10, a leaky plain command, Adam's rate fixed at 1e-3) with the non-recurrent model, seed 1:
# is its 0.906 / 0.912 the LSTM's, or the open command's? The same flags with discrete actions are
# train-hive-2ep-discrete-leaky-lr1e-3 (RESULTS.md, "The best recurrent recipe without the LSTM").
train-hive-2ep-cap10-leaky-lr1e-3: ITERS = 12000
train-hive-2ep-cap10-leaky-lr1e-3: PRECISION = --no-bf16
train-hive-2ep-cap10-leaky-lr1e-3: $(STAMP)
	$(call train_run,hive-2ep-cap10-leaky-lr1e-3,--model hive $(CAP10_LEAKY_FLAGS))

# The best non-recurrent recipe (train-hive-2ep-cap10-leaky-lr1e-3) from scratch with the team's
# memory of the barriers it has seen in each ant's observation (--sim.barrier-memory): the memory
# run above (train-hive-2ep-discrete-memory) had a constant command, so its team could not pool
# the memory; here the command lives. The detour round what the team has seen solves 0.706 of the
# blocked levels at 5 ants, round what it sees now 0.296 (RESULTS.md, "The best recipe with the
# team's memory of the barriers").
train-hive-2ep-cap10-leaky-lr1e-3-memory: ITERS = 12000
train-hive-2ep-cap10-leaky-lr1e-3-memory: PRECISION = --no-bf16
train-hive-2ep-cap10-leaky-lr1e-3-memory: $(STAMP)
	$(call train_run,hive-2ep-cap10-leaky-lr1e-3-memory,--model hive $(CAP10_LEAKY_FLAGS) --sim.barrier-memory)

# Its second seed (--seed 2), not run yet: is the memory's gain the recipe's or the seed's? Resumable across
# sessions from results/runs/ (RESULTS.md, "The best recipe with the team's memory of the barriers").
train-hive-2ep-cap10-leaky-lr1e-3-memory-seed2: ITERS = 12000
train-hive-2ep-cap10-leaky-lr1e-3-memory-seed2: PRECISION = --no-bf16
train-hive-2ep-cap10-leaky-lr1e-3-memory-seed2: SEED = 2
train-hive-2ep-cap10-leaky-lr1e-3-memory-seed2: $(STAMP)
	$(call train_run,hive-2ep-cap10-leaky-lr1e-3-memory-seed2,--model hive $(CAP10_LEAKY_FLAGS) --sim.barrier-memory)

# Its second seed (--seed 2): the first made the best non-recurrent running average inside the 2
# hours, so a second says whether that comes with the recipe or the seed (RESULTS.md, "The best
# recurrent recipe without the LSTM"); resumable across sessions from results/runs/.
train-hive-2ep-cap10-leaky-lr1e-3-seed2: ITERS = 12000
train-hive-2ep-cap10-leaky-lr1e-3-seed2: PRECISION = --no-bf16
train-hive-2ep-cap10-leaky-lr1e-3-seed2: SEED = 2
train-hive-2ep-cap10-leaky-lr1e-3-seed2: $(STAMP)
	$(call train_run,hive-2ep-cap10-leaky-lr1e-3-seed2,--model hive $(CAP10_LEAKY_FLAGS))

# The first seed carried on past its 2 hours (past the issue's budget), to test what the README
# named as what might close the non-recurrent gap, far more env-steps: a copy of
# results/runs/hive-2ep-cap10-leaky-lr1e-3 at its 120 minutes, continued with the same flags (and
# running average) to 240 minutes; resumable across sessions from results/runs/ (RESULTS.md, "The
# best recipe without the LSTM past its 2 hours").
train-hive-2ep-cap10-leaky-lr1e-3-long: ITERS = 24000
train-hive-2ep-cap10-leaky-lr1e-3-long: PRECISION = --no-bf16
train-hive-2ep-cap10-leaky-lr1e-3-long: $(STAMP)
	$(call start_from,hive-2ep-cap10-leaky-lr1e-3-long,hive-2ep-cap10-leaky-lr1e-3)
	$(call train_run,hive-2ep-cap10-leaky-lr1e-3-long,--model hive --max-std 10.0 --max-minutes 240 --ema 0.996 --ppo.epochs 2 --plain-command --command-negative-slope 0.01 --ppo.schedule fixed --ppo.learning-rate 1e-3)

# Second seeds of the pair (--seed 2), each to 20.5M env-steps (iteration 1,250), so that the leaky
# command's lead over no pooling is measured across two training seeds, not one
# (RESULTS.md, "Do the ants use the command?").
train-hive-2ep-discrete-leaky-lr1e-3-seed2: ITERS = 1251
train-hive-2ep-discrete-leaky-lr1e-3-seed2: PRECISION = --no-bf16
train-hive-2ep-discrete-leaky-lr1e-3-seed2: SEED = 2
train-hive-2ep-discrete-leaky-lr1e-3-seed2: $(STAMP)
	$(call train_run,hive-2ep-discrete-leaky-lr1e-3-seed2,$(LEAKY_FLAGS))

train-hive-2ep-discrete-leaky-lr1e-3-nopool-seed2: ITERS = 1251
train-hive-2ep-discrete-leaky-lr1e-3-nopool-seed2: PRECISION = --no-bf16
train-hive-2ep-discrete-leaky-lr1e-3-nopool-seed2: SEED = 2
train-hive-2ep-discrete-leaky-lr1e-3-nopool-seed2: $(STAMP)
	$(call train_run,hive-2ep-discrete-leaky-lr1e-3-nopool-seed2,$(LEAKY_FLAGS) --pooling none)

# The best recipe from scratch with the team's memory of the barriers it has seen in each ant's
# observation (--sim.barrier-memory, 5 numbers per barrier slot) and a command that cannot die
# (--plain-command; it was constant all the same, RESULTS.md, "The constant command"): the detour round what the team has seen solves 0.706 of the blocked levels
# at 5 ants, round what it sees now 0.296, the best model 0.453. Meant for 120 minutes in fp32;
# stopped by hand after 3,056 iterations (50.1M env-steps, 97 min): 0.684 / 0.700, no better than
# without the memory (RESULTS.md, "What the team sees", "Memory from scratch").
train-hive-2ep-discrete-memory: ITERS = 12000
train-hive-2ep-discrete-memory: PRECISION = --no-bf16
train-hive-2ep-discrete-memory: $(STAMP)
	$(call train_run,hive-2ep-discrete-memory,--model hive $(DISCRETE_RECIPE) --plain-command --sim.barrier-memory)

# The recurrent model with the discrete actions: train-hive-lstm-2ep-cap10 (which met the
# recurrent targets) with the buckets and entropy bonus of train-hive-2ep-discrete. No std, so no
# cap. Meant for 120 minutes in fp32; stopped at 10.5M env-steps, still on the curriculum's first
# stage (RESULTS.md, "The recurrent model with discrete actions").
train-hive-lstm-2ep-discrete: ITERS = 12000
train-hive-lstm-2ep-discrete: PRECISION = --no-bf16
train-hive-lstm-2ep-discrete: $(STAMP)
	$(call train_run,hive-lstm-2ep-discrete,--model hive-lstm $(DISCRETE_RECIPE))

# The pooling ablation at the best recipe: train-hive-2ep-discrete with no communication (each
# ant acts on its own observation). The first ablation, at 23.8M env-steps, found no pooling as
# good as attention; this asks it again of a better-trained model, at equal env-steps. Meant for
# 120 minutes in fp32: stopped after iteration 4,500 (73.7M env-steps, 100 min), the attention
# run's checkpoint it is compared with, then continued to the 120 minutes (86.9M env-steps) in a
# later session (RESULTS.md, "No pooling at the best recipe").
train-hive-2ep-discrete-nopool: ITERS = 12000
train-hive-2ep-discrete-nopool: PRECISION = --no-bf16
train-hive-2ep-discrete-nopool: $(STAMP)
	$(call train_run,hive-2ep-discrete-nopool,--model hive --pooling none $(DISCRETE_RECIPE))

# A second seed of the best recipe, train-hive-2ep-discrete with --seed 2: every comparison
# so far pairs runs on the same evaluation levels (McNemar), which measures the levels' noise,
# not the training seed's. 102.8M env-steps in 120 min in fp32, 4-18 points behind seed 1 at its
# checkpoints (RESULTS.md, "A second seed of the best recipe").
train-hive-2ep-discrete-seed2: ITERS = 12000
train-hive-2ep-discrete-seed2: PRECISION = --no-bf16
train-hive-2ep-discrete-seed2: SEED = 2
train-hive-2ep-discrete-seed2: $(STAMP)
	$(call train_run,hive-2ep-discrete-seed2,--model hive $(DISCRETE_RECIPE))

# The joint MLP baseline with the best recipe (train-hive-2ep-discrete's flags: discrete actions,
# 2 epochs, a running weight average, 120 minutes in fp32), so that the best-inside-2-hours table
# compares the three models at one recipe and one time budget (RESULTS.md, "The joint MLP at the
# best recipe"). Its width is the original's, 5 x 128 per layer (ModelConfig.mlp_width_per_ant).
# Stopped after 929 iterations (15.2M env-steps, 64 min) still on the curriculum's first stage,
# training success 0.11: 0.001 on the protocol; the make target resumes it from logs/.
train-mlp-2ep-discrete: ITERS = 12000
train-mlp-2ep-discrete: PRECISION = --no-bf16
train-mlp-2ep-discrete: $(STAMP)
	$(call train_run,mlp-2ep-discrete,--model mlp $(DISCRETE_RECIPE))

# The joint MLP baseline with the best Gaussian recipe (train-hive-2ep-2h's flags: 2 PPO epochs,
# the std capped at 1, a running weight average, 120 minutes; in fp32), since the discrete actions
# stall it (train-mlp-2ep-discrete). Stopped after 135 iterations (2.2M env-steps, 14 min): it
# stalled too, Adam's adapted rate at its cap of 1e-2 and the actor's last hidden layer dying
# (RESULTS.md, "The joint MLP for 2 hours").
train-mlp-2ep: ITERS = 12000
train-mlp-2ep: PRECISION = --no-bf16
train-mlp-2ep: $(STAMP)
	$(call train_run,mlp-2ep,--model mlp --max-std 1.0 --max-minutes 120 --ema 0.996 --ppo.epochs 2)

# train-mlp-2ep with Adam's rate fixed at 1e-3 (train-hive-2ep-lr1e-3's schedule), so that the
# rate cannot climb to the cap where the MLP's hidden units die: the MLP's 2-hour run, stopped after
# 2.9M env-steps to be continued (from logs/; its 42 MB checkpoint is not committed, so on a fresh
# clone it starts again) (RESULTS.md, "The joint MLP for 2 hours").
train-mlp-2ep-lr1e-3: ITERS = 12000
train-mlp-2ep-lr1e-3: PRECISION = --no-bf16
train-mlp-2ep-lr1e-3: $(STAMP)
	$(call train_run,mlp-2ep-lr1e-3,--model mlp --max-std 1.0 --max-minutes 120 --ema 0.996 --ppo.epochs 2 --ppo.schedule fixed --ppo.learning-rate 1e-3)

# A second seed of the no-pooling run, train-hive-2ep-discrete-nopool with --seed 2, so that the
# pooling ablation at the best recipe compares two seeds of each (RESULTS.md, "No pooling, a second seed").
train-hive-2ep-discrete-nopool-seed2: ITERS = 12000
train-hive-2ep-discrete-nopool-seed2: PRECISION = --no-bf16
train-hive-2ep-discrete-nopool-seed2: SEED = 2
train-hive-2ep-discrete-nopool-seed2: $(STAMP)
	$(call train_run,hive-2ep-discrete-nopool-seed2,--model hive --pooling none $(DISCRETE_RECIPE))

# The best recipe (train-hive-2ep-discrete) guided by the detour reference: after each PPO update,
# one pass of imitation of the detour's actions in the states where the MacGuffin's route bends
# round a barrier, its step size falling from 1e-3 to 0 between 50% and 80% of the 120 minutes
# (ppo.guide; RESULTS.md, "Guided by the detour").
train-hive-2ep-discrete-guided: ITERS = 12000
train-hive-2ep-discrete-guided: PRECISION = --no-bf16
train-hive-2ep-discrete-guided: $(STAMP)
	$(call train_run,hive-2ep-discrete-guided,--model hive $(DISCRETE_RECIPE) --guide.teacher detour)

# Fine-tuning the best model's final weights for 30 minutes on the paper's levels, guided by the
# detour at a tenth of the step size above (ft-guided; ft-guided-move imitates the teacher's move
# and not its turn), and the same without the guide (ft-control): whether imitation teaches a
# trained team the detour (RESULTS.md, "Guided by the detour").
FT_FLAGS = --init-from results/runs/hive-2ep-discrete/latest.pt --model hive --action-dist discrete --width 64 \
	--no-bf16 --ppo.epochs 2 --ppo.entropy-coef 0.001 --ants 5 --worlds 512 --iterations 12000 --seed 3 --max-minutes 30
train-ft-guided: $(STAMP)
	$(PY) hive.py train --run ft-guided $(FT_FLAGS) --guide.teacher detour --guide.learning-rate 1e-4 \
		$$([ -f logs/ft-guided/latest.pt ] && echo --resume)
train-ft-guided-move: $(STAMP)
	$(PY) hive.py train --run ft-guided-move $(FT_FLAGS) --guide.teacher detour --guide.learning-rate 1e-4 \
		--guide.imitate move $$([ -f logs/ft-guided-move/latest.pt ] && echo --resume)
train-ft-control: $(STAMP)
	$(PY) hive.py train --run ft-control $(FT_FLAGS) $$([ -f logs/ft-control/latest.pt ] && echo --resume)
# The same 30 minutes with the team's memory of the barriers it has seen in each ant's observation
# (--sim.barrier-memory; the base's weights get zero columns for the new numbers): whether a team
# that can remember where a barrier ends learns the detour (RESULTS.md, "What the team sees").
train-ft-memory: $(STAMP)
	$(PY) hive.py train --run ft-memory $(FT_FLAGS) --sim.barrier-memory $$([ -f logs/ft-memory/latest.pt ] && echo --resume)
# ... and guided by the detour round what the team has seen, which that observation holds: a
# teacher the student can represent, unlike the detour that reads the level (train-ft-guided).
train-ft-memory-guided: $(STAMP)
	$(PY) hive.py train --run ft-memory-guided $(FT_FLAGS) --sim.barrier-memory --guide.teacher detour-memory \
		--guide.learning-rate 1e-4 $$([ -f logs/ft-memory-guided/latest.pt ] && echo --resume)

# The best non-recurrent recipe's final weights (seed 1, at its 120 minutes) fine-tuned for 20
# minutes with Adam's fixed rate lowered from 1e-3 to 1e-4, the rest of the recipe as it was: whether
# the fixed rate's noise holds its training success at 0.78 (RESULTS.md, "The best recipe without the
# LSTM past its 2 hours"; the control is train-hive-2ep-cap10-leaky-lr1e-3-long after about as many updates).
train-ft-leaky-lr1e-4: $(STAMP)
	$(PY) hive.py train --run ft-leaky-lr1e-4 --init-from results/runs/hive-2ep-cap10-leaky-lr1e-3/latest.pt \
		--model hive --max-std 10.0 --width 64 --no-bf16 --plain-command --command-negative-slope 0.01 \
		--ppo.epochs 2 --ppo.schedule fixed --ppo.learning-rate 1e-4 --ema 0.996 --ants 5 --worlds 512 \
		--iterations 12000 --seed 3 --max-minutes 20 $$([ -f logs/ft-leaky-lr1e-4/latest.pt ] && echo --resume)

train-mlp: $(STAMP)
	$(call train_run,mlp,--model mlp)

# A second round: the non-recurrent and the recurrent model with the action std capped at 1
# (RESULTS.md, "Why Table 2's models fall short"); the same flags otherwise, at train-hive's budget (1,453
# iterations, 23.8M env-steps).
train-hive-maxstd: ITERS = 1453
train-hive-maxstd: $(STAMP)
	$(call train_run,hive-maxstd,--model hive --max-std 1.0)

train-hive-lstm-maxstd: ITERS = 1453
train-hive-lstm-maxstd: $(STAMP)
	$(call train_run,hive-lstm-maxstd,--model hive-lstm --max-std 1.0)

# A third round: the non-recurrent model with the original's discount, gamma 0.998 (ours is
# 0.99), the rest as train-hive, at its budget (RESULTS.md, "Why Table 2's models fall short").
train-hive-gamma: ITERS = 1453
train-hive-gamma: $(STAMP)
	$(call train_run,hive-gamma,--model hive --ppo.gamma 0.998)

# A fourth round: the non-recurrent model with 4x the worlds and half the rollout per
# iteration (2048 x 16 = 2x the samples per update, minibatches of the same 4096 samples),
# at train-hive's budget: 727 iterations x 32,768 = 23.8M env-steps (RESULTS.md, "Why Table 2's models fall short").
train-hive-batch: ITERS = 727
train-hive-batch: WORLDS = 2048
train-hive-batch: $(STAMP)
	$(call train_run,hive-batch,--model hive --ppo.steps-per-env 16 --ppo.minibatches 8)

# A fifth round: the non-recurrent model with the progress reward measured along the
# shortest path round the barriers (--sim.progress-distance path, sim/path.py) instead of
# the paper's straight line; evaluation is unchanged. train-hive's budget (RESULTS.md, "Why Table 2's
# models fall short").
train-hive-path: ITERS = 1453
train-hive-path: $(STAMP)
	$(call train_run,hive-path,--model hive --sim.progress-distance path)

# A sixth round: the non-recurrent model trained on levels where, half the time, the first
# barrier is drawn across the MacGuffin's straight line to the goal (--sim.blocking-barrier
# 0.5: 68% of full-distance levels then have one, against 37%), since 254 of the shipped
# model's 377 failures are on such levels; the curriculum holds them back until the paper's
# levels (stage 1); evaluation is unchanged. train-hive's budget.
train-hive-block: ITERS = 1453
train-hive-block: $(STAMP)
	$(call train_run,hive-block,--model hive --sim.blocking-barrier 0.5)

# The joint MLP without the level curriculum (the paper's levels from the first step, as the
# original trained): is the curriculum what lets our baseline learn? train-mlp's budget.
train-mlp-nocurriculum: ITERS = 1454
train-mlp-nocurriculum: CURRICULUM = 1
train-mlp-nocurriculum: $(STAMP)
	$(call train_run,mlp-nocurriculum,--model mlp)

# The pooling ablation: the non-recurrent model with mean, no and max pooling (attention is
# train-hive), at train-hive's budget: 1,453 iterations (23.8M env-steps), where that run stopped.
ablate-pooling: ITERS = 1453
ablate-pooling: $(STAMP)
	$(call train_run,pool-mean,--model hive --pooling mean)
	$(call train_run,pool-none,--model hive --pooling none)
	$(call train_run,pool-max,--model hive --pooling max)

# A second seed of the max-pooling run (the best at 8 ants): is it the pooling or the run?
ablate-pooling-seed2: ITERS = 1453
ablate-pooling-seed2: SEED = 2
ablate-pooling-seed2: $(STAMP)
	$(call train_run,pool-max-seed2,--model hive --pooling max)

# The pooling ablation with live commands: the best recipe (train-hive-2ep-discrete) with
# --plain-command, whose command cannot die as the LayerNorm + ReLU one did in the ablations above
# (RESULTS.md, "The dead command"), but whose refine's hidden ReLU died in 14 of its 15 runs with
# pooling, leaving the command constant: withdrawn (RESULTS.md, "The constant command"); for mean, max and no pooling, each to iteration 1,250 (1,251
# iterations, 20.5M env-steps); attention is train-hive-2ep-discrete-plaincmd's model_1250.pt.
LIVE_FLAGS = --model hive $(DISCRETE_RECIPE) --plain-command
ablate-pooling-live: ITERS = 1251
ablate-pooling-live: PRECISION = --no-bf16
ablate-pooling-live: $(STAMP)
	$(call train_run,live-mean,$(LIVE_FLAGS) --pooling mean)
	$(call train_run,live-max,$(LIVE_FLAGS) --pooling max)
	$(call train_run,live-none,$(LIVE_FLAGS) --pooling none)

# Further seeds of all four runs, the same 1,251 iterations: `make ablate-pooling-live-seedN`
# trains seed N of attention and no pooling (the paper's contrast, communication or none), then
# mean and max; how far apart the seeds of one pooling land is what the ablation's gaps are read
# against. A finished run resumes to no more iterations. (A pattern rule, so these targets are not
# in .PHONY: make skips pattern rules for phony targets.)
ablate-pooling-live-seed%: ITERS = 1251
ablate-pooling-live-seed%: PRECISION = --no-bf16
ablate-pooling-live-seed%: SEED = $*
ablate-pooling-live-seed%: $(STAMP)
	$(call train_run,live-attention-seed$*,$(LIVE_FLAGS) --pooling attention)
	$(call train_run,live-none-seed$*,$(LIVE_FLAGS) --pooling none)
	$(call train_run,live-mean-seed$*,$(LIVE_FLAGS) --pooling mean)
	$(call train_run,live-max-seed$*,$(LIVE_FLAGS) --pooling max)

# The pooling ablation with commands the ants use: the leaky fixed-rate recipe whose attention
# command the teams need (train-hive-2ep-discrete-leaky-lr1e-3 and its -seed2, 0.445 / 0.571 and
# 0.217 / 0.328 with another level's command; RESULTS.md, "Do the ants use the command?"), with mean
# and max pooling at the same seed and budget, 1,251 iterations (20.5M env-steps); its attention and
# no-pooling runs are the two pairs trained before. `make ablate-pooling-leaky-seedN` trains seed N of
# mean, then max (a pattern rule, so not in .PHONY).
ablate-pooling-leaky-seed%: ITERS = 1251
ablate-pooling-leaky-seed%: PRECISION = --no-bf16
ablate-pooling-leaky-seed%: SEED = $*
ablate-pooling-leaky-seed%: $(STAMP)
	$(call train_run,leaky-mean-seed$*,$(LEAKY_FLAGS) --pooling mean)
	$(call train_run,leaky-max-seed$*,$(LEAKY_FLAGS) --pooling max)

# The live ablation's table and bars (results/ablation-live.md, .json; results/plots/ablation-live.png),
# every seed of each pooling: attention's first is the plain-command run's model_1250.pt, the others
# their runs' final weights; five seeds of each.
LIVE_CKPTS = results/runs/hive-2ep-discrete-plaincmd/model_1250.pt results/runs/live-mean/latest.pt \
	results/runs/live-max/latest.pt results/runs/live-none/latest.pt \
	$(foreach p,attention mean max none,results/runs/live-$(p)-seed2/latest.pt) \
	$(foreach s,3 4 5,$(foreach p,attention none mean max,results/runs/live-$(p)-seed$(s)/latest.pt))
table-ablation-live: $(STAMP)
	$(PY) hive.py table --kind pooling --runs $(LIVE_CKPTS) --episodes $(EPISODES) --out results/ablation-live
	$(PY) hive.py plot --kind table --inputs results/ablation-live.json --out results/plots/ablation-live.png

# The leaky ablation's table and bars (results/ablation-leaky.md, .json; results/plots/ablation-leaky.png):
# two seeds of each pooling at 20.5M env-steps; attention's first is the 2-hour run's model_1250.pt.
LEAKY_CKPTS = results/runs/hive-2ep-discrete-leaky-lr1e-3/model_1250.pt \
	results/runs/hive-2ep-discrete-leaky-lr1e-3-seed2/latest.pt \
	$(foreach s,1 2,results/runs/leaky-mean-seed$(s)/latest.pt results/runs/leaky-max-seed$(s)/latest.pt) \
	results/runs/hive-2ep-discrete-leaky-lr1e-3-nopool/latest.pt results/runs/hive-2ep-discrete-leaky-lr1e-3-nopool-seed2/latest.pt
table-ablation-leaky: $(STAMP)
	$(PY) hive.py table --kind pooling --runs $(LEAKY_CKPTS) --episodes $(EPISODES) --out results/ablation-leaky
	$(PY) hive.py plot --kind table --inputs results/ablation-leaky.json --out results/plots/ablation-leaky.png

# The protocol's levels (1000, seed 5) played with other actions than its greedy means
# (hive.py eval --actions): name:checkpoint:actions:team sizes, one eval per size (a sampled run's
# noise depends on the world's ant slots, so sizes are not batched), written to
# results/eval/<name>-<actions>_ants<A>.json and _episodes.jsonl (RESULTS.md, "Greedy and sampled actions").
ACTION_EVALS ?= \
	hive-anneal:results/runs/hive-anneal/latest.pt:mean,sample:5,8 \
	hive-anneal-ema:results/runs/hive-anneal/ema_2643.pt:mean,sample:5,8 \
	hive-anneal-avg:results/runs/hive-anneal/avg_2150-2643.pt:mean,sample:5,8 \
	hive-2h:results/runs/hive-2h/latest.pt:sample,expected:5,8 \
	hive-2h-avg:results/runs/hive-2h/avg_2950-3450.pt:sample,expected:5,8 \
	hive-lstm-2h:results/runs/hive-lstm-2h/latest.pt:sample,expected:5,8 \
	hive-lstm-2h-ema:results/runs/hive-lstm-2h/ema_2664.pt:sample,expected:5,8 \
	hive-2ep:results/runs/hive-2ep/latest.pt:sample:5,8 \
	hive-2ep-2h:results/runs/hive-2ep-2h/latest.pt:sample:5,8 \
	hive-lstm-2ep:results/runs/hive-lstm-2ep/latest.pt:sample,expected:5,8 \
	hive-lstm-2ep-cap10:results/runs/hive-lstm-2ep-cap10/latest.pt:sample:5,8 \
	hive-2ep-cap10:results/runs/hive-2ep-cap10/latest.pt:sample:5,8 \
	hive-2ep-w128:results/runs/hive-2ep-w128/latest.pt:sample:5,8 \
	hive-2ep-lr1e-3:results/runs/hive-2ep-lr1e-3/latest.pt:sample:5,8 \
	hive-2ep-g995:results/runs/hive-2ep-g995/latest.pt:sample:5,8 \
	hive-2ep-lidar20:results/runs/hive-2ep-lidar20/latest.pt:sample:5,8 \
	hive-2ep-discrete:results/runs/hive-2ep-discrete/latest.pt:sample:5,8 \
	hive-2ep-block:results/runs/hive-2ep-block/latest.pt:sample:5,8 \
	hive-2ep-discrete-nopool:results/runs/hive-2ep-discrete-nopool/latest.pt:sample:5,8 \
	hive-2ep-discrete-seed2:results/runs/hive-2ep-discrete-seed2/latest.pt:sample:5,8
eval-actions: $(STAMP)
	@for spec in $(ACTION_EVALS); do \
		set -- $$(echo $$spec | tr : ' '); name=$$1; ckpt=$$2; acts=$$3; sizes=$$4; \
		for act in $$(echo $$acts | tr , ' '); do for a in $$(echo $$sizes | tr , ' '); do \
			out=results/eval/$${name}-$${act}_ants$${a}; \
			[ -f $$ckpt ] || { echo "skipped $$name: no $$ckpt"; continue; }; \
			echo "$$name ($$ckpt), $$act actions, $$a ants -> $$out.json"; \
			$(PY) hive.py eval --ckpt $$ckpt --ants $$a --episodes 1000 --seed 5 --actions $$act --json \
				--out $${out}_episodes.jsonl > $$out.json.tmp && mv $$out.json.tmp $$out.json \
				|| { rm -f $$out.json.tmp; exit 1; }; \
		done; done; \
	done

# Do the ants use their team's command? Each checkpoint on the protocol's levels at 5 and 8 ants
# with its own command, another world's (shuffled) and the mean over the worlds, paired level by
# level (scripts/command_test.py; RESULTS.md, "Do the ants use the command?"): the best recipe (its
# command measured dead: a sanity check), and runs whose command's part of the ants' heads varies
# (results/live_units_*.jsonl, the training metrics' command_spread). About 20 min on 2 cores.
COMMAND_CKPTS = \
	hive-2ep-discrete=results/runs/hive-2ep-discrete/latest.pt \
	pool-max=results/runs/pool-max/latest.pt \
	pool-max-seed2=results/runs/pool-max-seed2/latest.pt \
	hive-2ep-lr1e-3=results/runs/hive-2ep-lr1e-3/latest.pt \
	live-max-seed4=results/runs/live-max-seed4/latest.pt \
	leaky-lr1e-3-1250=results/runs/hive-2ep-discrete-leaky-lr1e-3/model_1250.pt \
	leaky-lr1e-3-seed2-1250=results/runs/hive-2ep-discrete-leaky-lr1e-3-seed2/model_1250.pt
eval-command: $(STAMP)
	$(PY) scripts/command_test.py --out results/eval/command $(COMMAND_CKPTS) > results/command.md.tmp \
		&& mv results/command.md.tmp results/command.md || { rm -f results/command.md.tmp; exit 1; }
	@echo "wrote results/command.md and results/eval/command/"

# What the command carries (scripts/command_probe.py; RESULTS.md, "What the command carries"):
# linear probes of the command for facts about the world, beside the mean observation, and where
# the attention looks, on 256 of the protocol's levels, and for the recurrent runs the same of the
# LSTM's cell state. The dead-command best recipe (a check: its command explains nothing), max
# pooling (a command that varies, unused), and the runs that use theirs.
PROBE_CKPTS = \
	hive-2ep-discrete=results/runs/hive-2ep-discrete/latest.pt \
	pool-max=results/runs/pool-max/latest.pt \
	hive-2ep-lr1e-3=results/runs/hive-2ep-lr1e-3/latest.pt \
	leaky-lr1e-3-1250=results/runs/hive-2ep-discrete-leaky-lr1e-3/model_1250.pt \
	leaky-lr1e-3-seed2-1250=results/runs/hive-2ep-discrete-leaky-lr1e-3-seed2/model_1250.pt \
	leaky-lr1e-3-final=results/runs/hive-2ep-discrete-leaky-lr1e-3/latest.pt \
	lstm-cap10=results/runs/hive-lstm-2ep-cap10/latest.pt \
	lstm-leaky-final=results/runs/hive-lstm-2ep-cap10-leaky-lr1e-3/latest.pt \
	lstm-leaky-seed2-final=results/runs/hive-lstm-2ep-cap10-leaky-lr1e-3-seed2/latest.pt \
	lstm-plain-lr1e-3-final=results/runs/hive-lstm-2ep-cap10-plain-lr1e-3/latest.pt \
	lstm-plain-lr1e-3-seed2-final=results/runs/hive-lstm-2ep-cap10-plain-lr1e-3-seed2/latest.pt \
	cap10-leaky-lr1e-3-final=results/runs/hive-2ep-cap10-leaky-lr1e-3/latest.pt \
	lstm-leaky-seed3-final=results/runs/hive-lstm-2ep-cap10-leaky-lr1e-3-seed3/latest.pt \
	cap10-leaky-lr1e-3-seed2-final=results/runs/hive-2ep-cap10-leaky-lr1e-3-seed2/latest.pt
probe-command: $(STAMP)
	$(PY) scripts/command_probe.py --jsonl results/command_probe.jsonl $(PROBE_CKPTS) > results/command-probe.md.tmp \
		&& mv results/command-probe.md.tmp results/command-probe.md || { rm -f results/command-probe.md.tmp; exit 1; }
	@echo "wrote results/command-probe.md and results/command_probe.jsonl"

# The references that play without learning, on the protocol's levels: the straight push, the
# detour (the same push along the shortest route round the barriers, reading the level) and the
# detour round only what the team's LiDAR sees now or has seen this episode, at 5 and 8 ants
# (RESULTS.md, "What the world allows", "What the team sees").
eval-references: $(STAMP)
	@mkdir -p results/eval
	@for p in scripted detour detour-view detour-memory; do for a in 5 8; do out=results/eval/$${p}_ants$${a}; echo "$$p, $$a ants -> $$out.json"; \
		$(PY) hive.py eval --policy $$p --ants $$a --episodes 1000 --seed 5 --json --out $${out}_episodes.jsonl \
			> $$out.json.tmp && mv $$out.json.tmp $$out.json || { rm -f $$out.json.tmp; exit 1; }; \
	done; done

# Copy a run's checkpoint and metrics into results/runs/RUN/ (to commit, so a fresh clone
# continues it); `publish` also ships it as results/checkpoints/RUN.pt (what `make table` reads),
# the latest checkpoint or, with IT=N, the run's periodic logs/RUN/model_N.pt.
save-run:
	@[ -f logs/$(RUN)/latest.pt ] || { echo "save-run: no run logs/$(RUN) (give RUN=<name>)"; exit 2; }
	mkdir -p results/runs/$(RUN)
	cp logs/$(RUN)/latest.pt logs/$(RUN)/metrics.jsonl logs/$(RUN)/config.json logs/$(RUN)/command.txt results/runs/$(RUN)/

publish: save-run
	mkdir -p results/checkpoints
	cp logs/$(RUN)/$(if $(IT),model_$(IT).pt,latest.pt) results/checkpoints/$(RUN).pt

CKPTS = $(wildcard results/checkpoints/hive.pt results/checkpoints/hive-lstm.pt results/checkpoints/mlp.pt)
EPISODES ?= 1000

# The pooling ablation's checkpoints: attention is the shipped non-recurrent model, the others
# the committed runs of `make ablate-pooling`.
ABLATION_CKPTS = $(wildcard results/checkpoints/hive.pt results/runs/pool-mean/latest.pt \
	results/runs/pool-max/latest.pt results/runs/pool-none/latest.pt)

# Table 2 with the paper's protocol (1000 held-out episodes per row) for the shipped checkpoints,
# then the pooling ablation the same way (5 and 8 ants); rows of results/table2.json or
# results/ablation.json whose checkpoint is unchanged (SHA-256) are kept, not rerun.
table: $(STAMP)
	$(PY) hive.py table --runs $(CKPTS) --episodes $(EPISODES) --out results/table2
	$(if $(ABLATION_CKPTS),$(PY) hive.py table --kind pooling --runs $(ABLATION_CKPTS) --episodes $(EPISODES) \
		--out results/ablation)

# Success against team size (1 to 16 ants), TEAM_EPISODES per size, for each name:checkpoint of
# TEAM_MODELS: the shipped HIVE models and the best runs of each kind inside the 2 hours
# (RESULTS.md, "Team size"; TEAM_MODELS=hive-lstm:results/checkpoints/hive-lstm.pt redoes one only).
TEAM_EPISODES ?= 200
TEAM_MODELS ?= hive:results/checkpoints/hive.pt hive-lstm:results/checkpoints/hive-lstm.pt \
	hive-2ep:results/runs/hive-2ep/latest.pt hive-2ep-discrete:results/runs/hive-2ep-discrete/latest.pt \
	hive-lstm-2ep-cap10-avg:results/runs/hive-lstm-2ep-cap10/avg_4625-5124.pt \
	hive-lstm-2ep-cap10-leaky-ema:results/checkpoints/hive-lstm-best.pt
team-size: $(STAMP)
	mkdir -p results/eval
	for spec in $(TEAM_MODELS); do name=$${spec%%:*}; ckpt=$${spec#*:}; [ -f $$ckpt ] && $(PY) hive.py eval \
		--ckpt $$ckpt --ants 1-16 --episodes $(TEAM_EPISODES) --json > results/eval/team_size_$$name.json; done; true

# The README's and RESULTS.md's figures from the committed results.
plots: $(STAMP)
	$(PY) hive.py runs --inputs $(wildcard results/runs/*) --last 100 --out results/runs.md
	$(PY) hive.py plot --kind curves --inputs $(wildcard results/runs/*) --smooth 10 --out results/plots/curves.png
	$(if $(wildcard results/eval/team_size_*.json),$(PY) hive.py plot --kind team-size \
		--inputs $(wildcard results/eval/team_size_*.json) --out results/plots/team_size.png)
	$(if $(wildcard results/table2.json),$(PY) hive.py plot --kind table --inputs results/table2.json \
		--out results/plots/table2.png)
	$(if $(wildcard results/ablation.json),$(PY) hive.py plot --kind table --inputs results/ablation.json \
		--out results/plots/ablation.png)

render: $(STAMP)
	$(PY) hive.py render --seed 0 --out results/world.png --rays

# The main job on a small default (a few minutes): the shipped non-recurrent model on 100
# held-out levels at 5 and 8 ants, and one episode (world 10, a success) as a rerun replay
# and a snapshot strip.
demo: $(STAMP)
	$(PY) hive.py eval --ckpt results/checkpoints/hive.pt --ants 5,8 --episodes 100
	$(PY) hive.py replay --ckpt results/checkpoints/hive.pt --ants 5 --seed 5 --world 10 --rays \
		--out results/demo/episode.rrd --strip results/demo/strip.png
	@echo "demo: replay in results/demo/episode.rrd (open it with: .venv/bin/rerun results/demo/episode.rrd)," \
		"snapshots in results/demo/strip.png"

clean:
	rm -rf .venv .pytest_cache .benchmarks
