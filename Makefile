# The two commands of the README: `make run` (the main job) and `make test`.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
DEVSTAMP := $(VENV)/.installed-dev

.PHONY: run test lint bench clean

# setup.py builds csrc/ompl_extra.cpp (TRRT, BiTRRT, PDST, EST) against Debian's OMPL 1.5.2, fetched with
# apt-get download (about 13 MB, ~20 s with the compile); without apt or g++ the install goes on without them
$(STAMP): pyproject.toml setup.py csrc/ompl_extra.cpp
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e .
	touch $(STAMP)

# the test tools, Stable-Baselines3 (the PPO smoke test) and Ray (the ray backend's tests): not needed by `make run`
$(DEVSTAMP): $(STAMP)
	$(BIN)/python -m pip install --quiet -e '.[dev]'
	touch $(DEVSTAMP)

run: $(STAMP)
	$(BIN)/ttrobot run --throws 200

test: $(DEVSTAMP)
	$(BIN)/ruff check src tests benchmarks
	$(BIN)/mypy
	$(BIN)/python -m pytest

lint: $(DEVSTAMP)
	$(BIN)/ruff check src tests benchmarks
	$(BIN)/mypy

bench: $(DEVSTAMP)
	$(BIN)/python benchmarks/check_physics.py
	$(BIN)/python benchmarks/bench_sim.py
	$(BIN)/python benchmarks/bench_estimate.py
	$(BIN)/python benchmarks/bench_planning.py --targets 1000
	$(BIN)/python benchmarks/bench_strike.py
	$(BIN)/python benchmarks/bench_env.py

clean:
	rm -rf $(VENV) build *.egg-info src/*.egg-info src/ttrobot/planning/_ompl152 src/ttrobot/planning/_ompl_extra*
