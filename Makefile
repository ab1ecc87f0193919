# pursuit — developer entry points. Every target creates .venv on first use.
PY        ?= python3
VENV      ?= .venv
BIN       := $(VENV)/bin
BENCHVENV ?= .venv-bench
STAMP     := $(VENV)/.installed
DEMO_OUT  ?= demo-output
PYTEST_ARGS ?=
export OMP_NUM_THREADS ?= 2

.PHONY: install browser test test-slow test-all demo check lint format bench bench-env bench-train crosscheck clean

$(STAMP): pyproject.toml
	$(PY) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q -e '.[dev]'
	@echo "compiling the environment kernels once (about a minute) ..."
	$(BIN)/python -c "import numpy as np, pursuit; e = pursuit.make_vec_env(num_envs=2); e.reset(); e.step(np.zeros((2, e.num_agents, 2)))"
	touch $(STAMP)

install: $(STAMP)  ## create .venv with the package and its test dependencies

# Debian's headless Chromium and its WebDriver, for the replay viewer's browser test
# (tests/policies/test_replay_browser.py). Needs root or sudo (CI runs as root); skipped when both
# are already on the PATH. Nothing else is downloaded: Selenium is given the driver's path.
browser:  ## install chromium + chromium-driver (Debian packages, as root) for the browser test
	@if command -v chromium >/dev/null 2>&1 && command -v chromedriver >/dev/null 2>&1; then \
		echo "browser: $$(chromium --version 2>/dev/null) and chromedriver already installed"; \
	else \
		start=$$(date +%s); sudo=$$( [ "$$(id -u)" -eq 0 ] || echo sudo ); \
		$$sudo apt-get update -q \
			&& $$sudo env DEBIAN_FRONTEND=noninteractive apt-get install -y -q chromium chromium-driver \
			&& echo "browser: installed in $$(( $$(date +%s) - start )) s"; \
	fi

test: $(STAMP)  ## the default test suite (fast; slow tests excluded)
	$(BIN)/python -m pytest -m "not slow" $(PYTEST_ARGS)

$(VENV)/.ray-installed: $(STAMP)
	$(BIN)/python -m pip install -q -e '.[ray]'
	touch $@

# The TorchRL/BenchMARL extras (torch pinned inside them); tests marked `torchrl` skip without.
$(VENV)/.torchrl-installed: $(STAMP)
	$(BIN)/python -m pip install -q -e '.[benchmarl]'
	touch $@

test-slow: $(VENV)/.ray-installed $(VENV)/.torchrl-installed  ## the slow tests (fault injection, memory, sweeps incl. Ray) and the TorchRL/BenchMARL ones; CI runs them
	$(BIN)/python -m pytest -m "slow or torchrl" $(PYTEST_ARGS); rc=$$?; [ $$rc -eq 5 ] && exit 0; exit $$rc

test-all: $(STAMP)
	$(BIN)/python -m pytest $(PYTEST_ARGS)

demo: $(STAMP)  ## the main job on an embedded default; prints where its outputs went
	$(BIN)/pursuit demo --out $(DEMO_OUT)

lint: $(STAMP)
	$(BIN)/ruff check src tests benchmarks examples
	$(BIN)/ruff format --check src tests benchmarks examples

format: $(STAMP)
	$(BIN)/ruff format src tests benchmarks examples
	$(BIN)/ruff check --fix src tests benchmarks examples

check: lint $(STAMP)  ## ruff (lint + format check), mypy and the fast tests
	$(BIN)/mypy
	$(BIN)/python -m pytest -m "not slow" -q $(PYTEST_ARGS)

$(BENCHVENV)/.installed: pyproject.toml benchmarks/requirements.txt
	$(PY) -m venv $(BENCHVENV)
	$(BENCHVENV)/bin/python -m pip install -q --upgrade pip
	$(BENCHVENV)/bin/python -m pip install -q -e . -r benchmarks/requirements.txt
	touch $@

bench: bench-env bench-train  ## side-by-side benchmarks against the peers (separate venv)

bench-env: $(BENCHVENV)/.installed
	$(BENCHVENV)/bin/python benchmarks/env_throughput.py

bench-train: $(BENCHVENV)/.installed
	$(BENCHVENV)/bin/python benchmarks/train_throughput.py

crosscheck: $(BENCHVENV)/.installed  ## BenchMARL's MADDPG vs pursuit's on the paper game (docs/results/crosscheck.md)
	$(BENCHVENV)/bin/python benchmarks/crosscheck.py

clean:
	rm -rf $(VENV) $(BENCHVENV) build dist src/*.egg-info .pytest_cache .mypy_cache .ruff_cache
