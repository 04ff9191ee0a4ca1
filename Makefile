# ff — every set-up step lives here so that a fresh clone needs only `make demo` / `make test`.
SHELL := /bin/bash
.SHELLFLAGS := -e -o pipefail -c
.DEFAULT_GOAL := demo

PYTHON ?= python3.11
VENV := .venv
VENV_STAMP := $(VENV)/.ff-installed
# Sourced before every step that needs ROS: the venv (its activate script also puts the venv on
# AMENT_PREFIX_PATH / CMAKE_PREFIX_PATH, see tools/venv_ros_hook.sh) and, once built, the workspace.
ROS_ENV := source $(VENV)/bin/activate && { [ ! -f install/setup.bash ] || source install/setup.bash; }
# Each run gets its own DDS domain and stays on this machine, so parallel runs never hear each other.
export ROS_AUTOMATIC_DISCOVERY_RANGE ?= LOCALHOST
RUN_DOMAIN_ID := $(shell echo $$(( $$$$ % 200 + 1 )))

.PHONY: capture envelope venv build test demo bench lint format clean browser console faults soak hostile delay

venv: $(VENV_STAMP)

$(VENV_STAMP): requirements.txt tools/fix_ros_cmake_paths.py tools/venv_ros_hook.sh
	$(PYTHON) -m venv $(VENV)
	$(VENV)/bin/python -m pip install --quiet --upgrade "pip==$$(sed -n 's/^pip==//p' requirements.txt)"
	$(VENV)/bin/python -m pip install --quiet --no-deps -r requirements.txt
	$(VENV)/bin/python -m pip check
	$(VENV)/bin/python tools/fix_ros_cmake_paths.py $(VENV)
	grep -q 'ff: venv_ros_hook' $(VENV)/bin/activate || cat tools/venv_ros_hook.sh >> $(VENV)/bin/activate
	touch $@

# The console's front-end packages (three.js, urdf-loader), exactly as the lock file says.
WEB_DEPS := src/ff_console/web/node_modules/.ff-installed
$(WEB_DEPS): src/ff_console/web/package-lock.json
	npm ci --prefix src/ff_console/web --ignore-scripts --no-audit --no-fund
	touch $@

# colcon's settings live in colcon.meta (per package) and colcon_defaults.yaml (symlink install, output).
build: venv $(WEB_DEPS)
	$(ROS_ENV) && colcon build

# Debian's Chromium for the console's browser tests: installed where it is missing and we are root;
# elsewhere those tests fail saying so (they are never skipped).
browser:
	@command -v chromium >/dev/null || { [ "$$(id -u)" = 0 ] && apt-get update -qq && \
	  DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium >/dev/null; } || \
	  echo "chromium is missing and cannot be installed here: the console's browser tests will fail"

# The suite on two workers, then the latency-bounding files alone (tools/run_tests.sh).
test: build browser
	$(ROS_ENV) && export ROS_DOMAIN_ID=$(RUN_DOMAIN_ID) && tools/run_tests.sh

# `make demo URDF=path/to/robot.urdf EE_FRAME=tool0` runs it on a robot of one's own; `make demo PLANT=mujoco`
# on the MuJoCo plant (ff_sim's plant parameter: kinematic, the default, or mujoco; docs/physics.md).
EE_FRAME ?= ee
PLANT ?= kinematic
demo: build
	$(ROS_ENV) && export ROS_DOMAIN_ID=$(RUN_DOMAIN_ID) && python -m ff_bringup.teleop_demo --bag-root bags \
	  $(if $(URDF),--urdf "$(URDF)") --ee-frame "$(EE_FRAME)" --plant "$(PLANT)"

# `make console URDF=path/to/robot.urdf EE_FRAME=tool0` as for make demo.
console: build
	@echo "console: http://127.0.0.1:8080/   (Foxglove/Lichtblick: ws://127.0.0.1:8765)"
	$(ROS_ENV) && export ROS_DOMAIN_ID=$(RUN_DOMAIN_ID) && ff launch install/ff_console/share/ff_console/launch/console_demo.yaml \
	  $(if $(URDF),urdf_path:="$(abspath $(URDF))") ee_frame:="$(EE_FRAME)" plant:="$(PLANT)"

# Operator and robot on two hosts (network namespaces, nftables): needs root, as CI has. Writes docs/faults.md.
faults: build
	$(ROS_ENV) && cd test && python -m faults --report ../docs/faults.md

# Issue 20's delay study (docs/delay.md): `ff delay-trials` at each round trip, DELAY_RUNS seeded runs, with
# and without the predictive display, 10 % jitter and 1 % loss; BLAS single-threaded (each solve is tiny: a
# threaded BLAS only contends for the cores, measured 4x slower on a loaded machine).
DELAY_ROUND_TRIPS ?= 0,0.6,1,2.5,7
DELAY_RUNS ?= 20
DRIFT_ROUND_TRIPS ?= 0.6,1,2.5,7
delay: build
	$(ROS_ENV) && export ROS_DOMAIN_ID=$(RUN_DOMAIN_ID) && python -m pytest -q -m link_timing test/test_link.py
	$(ROS_ENV) && export OPENBLAS_NUM_THREADS=1 OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 && mkdir -p build/delay && \
	  ff delay-trials --round-trip $(DELAY_ROUND_TRIPS) --runs $(DELAY_RUNS) --json build/delay/prediction.json && \
	  ff delay-trials --round-trip $(DELAY_ROUND_TRIPS) --runs $(DELAY_RUNS) --no-prediction \
	    --json build/delay/no_prediction.json && \
	  ff delay-trials --round-trip $(DRIFT_ROUND_TRIPS) --model-error --json build/delay/model_error.json && \
	  python tools/delay_report.py build/delay/prediction.json build/delay/no_prediction.json \
	    build/delay/model_error.json docs/delay

# The full approach with periodic faults, 10 minutes (make soak DURATION=3600 for longer); docs/faults.md.
DURATION ?= 600
soak: build
	$(ROS_ENV) && cd test && python -m faults.soak --duration $(DURATION)

# The hostile-input suite exhaustively (many generated cases, random seeds) and its measurements
# (docs/hostile_input.md); `make test` runs the same suite with few fixed cases.
hostile: build
	$(ROS_ENV) && export ROS_DOMAIN_ID=$(RUN_DOMAIN_ID) && cd test && python -m hostile

# The capture envelope of tecsas for the paper's target (issue 14), ~2-4 min on 2 cores: docs/envelope.*
# (cached in ~/.cache/ff/envelope: a rerun or an extended grid computes only new points).
# make envelope SCHEDULER=tcp://HOST:PORT runs it on a Dask cluster (docs/envelope.md).
ENVELOPE_GRID = --spin-rates 0,1,2,3,4,5,6,7,8,10 --spin-axis 0,0,1 --tumble 0.2,0,1 --tumble 0.5,0,1
envelope: build
	$(ROS_ENV) && ff envelope $(ENVELOPE_GRID) --no-figure4 --samples 3 $(if $(SCHEDULER),--scheduler $(SCHEDULER)) \
		--json docs/envelope.json --csv docs/envelope.csv --png docs/envelope.png

# The approach and the grasp from the planned and the naive start, and the sweep of closing speed and tracking
# error (issue 19), ~2-4 min on 2 cores: docs/capture.{json,md,png}, docs/capture_sweep.png, a bag per start in bags/.
capture: build
	$(ROS_ENV) && python -m ff_bringup.capture_study --json docs/capture.json --png docs/capture.png \
		--markdown docs/capture.md --bag-root bags

bench: build browser
	$(ROS_ENV) && export ROS_DOMAIN_ID=$(RUN_DOMAIN_ID) && python bench/run_all.py --markdown docs/benchmarks.md

lint: venv
	$(VENV)/bin/ruff check src test bench tools
	$(VENV)/bin/ruff format --check src test bench tools

format: venv
	$(VENV)/bin/ruff format src test bench tools
	$(VENV)/bin/ruff check --fix src test bench tools

clean:
	rm -rf build install log
