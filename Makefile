# svae_lab — run `make help` for the targets.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
export PIP_DISABLE_PIP_VERSION_CHECK := 1

.DEFAULT_GOAL := help
.PHONY: help install system-packages ros-bridge ros-demo ros2-demo test test-fast lint format simulate reproduce reproduce-quick robustness ui benchmark clean slurm-up slurm-down server server-down docs docs-serve docs-figures
UI_PORT ?= 5000
SERVER_PORT ?= 5001
DOCS_PORT ?= 8000
BUNDLE ?=
SWEEP ?= quick
ROS_DEMO_DIR ?= outputs/ros-demo
ROS2_DEMO_DIR ?= outputs/ros2-demo
ROS_DEMO_SIMULATOR ?= $(if $(BUNDLE),default,tiny)

help: ## List the targets and what they do
	@grep -E '^[a-zA-Z0-9_-]+:.*## ' $(MAKEFILE_LIST) | awk 'BEGIN {FS = ":.*## "}; {printf "  %-18s %s\n", $$1, $$2}'

$(STAMP): pyproject.toml constraints.txt
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -c constraints.txt -e '.[dev]'
	touch $(STAMP)

install: $(STAMP) ## Create .venv and install svae_lab with its dev tools (pinned by constraints.txt; no-op when done)

system-packages: ## Install the Debian packages of scripts/system-packages.txt that are missing (root + apt-get)
	bash scripts/install-system-packages.sh

ros-bridge: $(STAMP) system-packages ## Let .venv import the system's rospy and ROS message packages (svae_lab.ros.bridge)
	$(BIN)/python -m svae_lab.ros.bridge

test: $(STAMP) system-packages ros-bridge ## Install if needed, then run the whole test suite
	$(BIN)/python -m pytest -q

test-fast: $(STAMP) ## Install if needed, then the tests not marked slow or integration
	$(BIN)/python -m pytest -q -m 'not slow and not integration'

lint: $(STAMP) ## ruff check and format check, and the import contracts of pyproject.toml (lint-imports)
	$(BIN)/ruff check src tests benchmarks scripts docs/hooks
	$(BIN)/ruff format --check src tests benchmarks scripts docs/hooks
	$(BIN)/lint-imports --no-cache

format: $(STAMP) ## Apply ruff's fixes and formatting
	$(BIN)/ruff check --fix src tests benchmarks scripts docs/hooks
	$(BIN)/ruff format src tests benchmarks scripts docs/hooks

simulate: $(STAMP) ## Write the default simulated benchmark (cached) and its preview figure
	$(BIN)/python -m svae_lab.simulate --preview

reproduce: $(STAMP) ## The paper's protocol: 5 methods x 10 seeds on the simulated benchmark, then reports/paper/
	$(BIN)/python -m svae_lab.simulate --preview
	$(BIN)/python -m svae_lab.train -m experiment=paper
	$(BIN)/python -m svae_lab.report --sweep paper --name paper

reproduce-quick: $(STAMP) ## The same five methods on a small budget (3 seeds, svae_uni 5 epochs), then reports/quick/
	$(BIN)/python -m svae_lab.simulate --preview
	$(BIN)/python -m svae_lab.train -m experiment=quick
	$(BIN)/python -m svae_lab.report --sweep quick --name quick

robustness: $(STAMP) ## The trained runs of sweep SWEEP (default quick) under the six sensor faults, then its report again
	$(BIN)/python -m svae_lab.evaluate --sweep $(SWEEP) corruption=beam_dropout severity=0.1,0.3,0.5
	$(BIN)/python -m svae_lab.evaluate --sweep $(SWEEP) corruption=blocked_sector severity=0.05,0.1,0.25
	$(BIN)/python -m svae_lab.evaluate --sweep $(SWEEP) corruption=range_noise severity=0.01,0.03,0.1
	$(BIN)/python -m svae_lab.evaluate --sweep $(SWEEP) corruption=encoder_bias severity=0.05,0.1,0.2
	$(BIN)/python -m svae_lab.evaluate --sweep $(SWEEP) corruption=frozen_encoder severity=0.25,0.5,1
	$(BIN)/python -m svae_lab.evaluate --sweep $(SWEEP) corruption=scan_delay severity=1,2,5
	$(BIN)/python -m svae_lab.report --sweep $(SWEEP) --name $(SWEEP)

ui: $(STAMP) ## The MLflow UI over the project's store, on 127.0.0.1 only (UI_PORT=5000)
	@mkdir -p mlruns/artifacts
	@echo "MLflow UI: http://127.0.0.1:$(UI_PORT)  (store: mlruns/mlflow.db; Ctrl-C stops it)"
	$(BIN)/mlflow ui --backend-store-uri sqlite:///$(CURDIR)/mlruns/mlflow.db \
		--default-artifact-root $(CURDIR)/mlruns/artifacts --host 127.0.0.1 --port $(UI_PORT)

ros-demo: $(STAMP) system-packages ros-bridge ## A simulated test run's bag played to the ROS detector node on a real roscore, checked against predict (BUNDLE=DIR, else a quick SVAE is trained)
	$(BIN)/python -m svae_lab.ros.demo $(if $(BUNDLE),$(BUNDLE),--train) --simulator $(ROS_DEMO_SIMULATOR) --work $(ROS_DEMO_DIR)

ros2-demo: $(STAMP) ## A simulated test run as a ROS 2 bag, played at the scanner's rate over Cyclone DDS (loopback) to the ROS 2 node, checked against predict (BUNDLE=DIR, else a quick SVAE is trained)
	$(BIN)/python -m svae_lab.ros2.demo $(if $(BUNDLE),$(BUNDLE),--train) --simulator $(ROS_DEMO_SIMULATOR) --work $(ROS2_DEMO_DIR)

slurm-up: ## Start a single-node SLURM cluster on this machine (root; state in .slurm/); prints SLURM_CONF
	bash scripts/slurm-local.sh up

slurm-down: ## Stop the local SLURM cluster's daemons (by their PIDs)
	bash scripts/slurm-local.sh down

server: $(STAMP) ## The shared tracking server: mlflow server on PostgreSQL, artefact proxy, basic auth, 127.0.0.1:SERVER_PORT (5001); credentials from MLFLOW_TRACKING_USERNAME/PASSWORD or ~/.mlflow/credentials
	SERVER_PORT=$(SERVER_PORT) bash scripts/tracking-server.sh up

server-down: ## Stop the tracking server and its PostgreSQL (by their PIDs)
	SERVER_PORT=$(SERVER_PORT) bash scripts/tracking-server.sh down

benchmark: $(STAMP) ## Training throughput of each method beside a bare PyTorch loop, and the matmul rate
	$(BIN)/python benchmarks/throughput.py

docs: $(STAMP) ## Build the documentation site strictly into site/ (a broken link or reference fails)
	$(BIN)/mkdocs build --strict

docs-serve: $(STAMP) ## Serve the documentation on http://127.0.0.1:DOCS_PORT (8000), rebuilt on edits
	$(BIN)/mkdocs serve --dev-addr 127.0.0.1:$(DOCS_PORT)

docs-figures: $(STAMP) ## Redraw the site's pictures under docs/images/ (preview, Table 1 bars, Detector timeline)
	$(BIN)/python scripts/docs_figures.py all

clean: ## Remove caches and outputs (keeps .venv and mlruns/)
	rm -rf .pytest_cache .ruff_cache outputs multirun site
