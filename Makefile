# Set-up and the two commands of README.md. Works on a fresh Debian 12 machine with Python 3.11.
PYTHON ?= python3.11
VENV   ?= .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
DEMO   ?= demo-out

.PHONY: setup osmesa demo test test-fast bench generalize default-model reproduce clean

setup: osmesa $(STAMP)

# libOSMesa is the off-screen OpenGL the renderer uses; install it when missing (we run as root).
osmesa:
	@if ! ldconfig -p 2>/dev/null | grep -q 'libOSMesa\.so'; then \
	  echo "installing libosmesa6"; \
	  (apt-get update -qq && apt-get install -y -qq libosmesa6) >/dev/null || \
	  { echo "error: could not install libosmesa6 (need root and Debian's package registry)"; exit 1; }; \
	fi

$(STAMP): pyproject.toml constraints.txt
	@$(PYTHON) -c "import ensurepip, venv" 2>/dev/null || { echo "installing python3-venv"; \
	  (apt-get update -qq && apt-get install -y -qq python3-venv) >/dev/null || \
	  { echo "error: $(PYTHON) lacks venv/ensurepip and apt-get could not install python3-venv"; exit 1; }; }
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip
	$(BIN)/pip install -q -c constraints.txt -e '.[test]'
	touch $(STAMP)

demo: setup
	$(BIN)/python -m biomotion.pipeline.demo --out $(DEMO)

test: setup
	$(BIN)/python -m pytest -q

test-fast: setup
	$(BIN)/python -m pytest -q -m "not slow"

bench: setup
	$(BIN)/python benchmarks/bench_label.py
	$(BIN)/python benchmarks/bench_render.py
	$(BIN)/python benchmarks/bench_detect.py
	$(BIN)/python benchmarks/bench_pipeline.py
	$(BIN)/python benchmarks/bench_view_tracking.py

# Leave-one-subject-out accuracy from rendered pixels (needs the motion capture: BIOMOTION_MOCAP=DIR).
generalize: setup
	$(BIN)/python benchmarks/generalize.py

# Rebuild the default model shipped in the package (src/biomotion/data/default_model.json) from
# synthetic gaits and the CMU ASF/AMC motion capture (BIOMOTION_MOCAP=DIR).
default-model: setup
	$(BIN)/python -m biomotion.label.default

clean:
	rm -rf $(VENV) $(DEMO) .pytest_cache

# The paper's experiments (docs/RESULTS.md), clean and from pixels, synthetic subject and (when the
# motion capture is found: BIOMOTION_MOCAP=DIR) the Bandai-Namco actor.
RESULTS ?= docs/results
reproduce: setup
	$(BIN)/python benchmarks/reproduce.py --out $(RESULTS)
