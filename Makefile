# Two commands set everything up from nothing: `make run` and `make test`.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed

.PHONY: run test bench lint clean viewer-deps mutation

$(STAMP): requirements.txt requirements-dev.txt setup.py setup.cfg
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --disable-pip-version-check -r requirements-dev.txt
	$(BIN)/python -m pip install -q --disable-pip-version-check --no-deps --no-build-isolation -e .
	touch $@

## The main job: bring-up of the three nodes at 6 Hz for 3 s, with the live-vs-offline summary.
run: $(STAMP)
	$(BIN)/finger-tap bringup --coefficients config/coefficients_6hz.yaml --duration 3

## Debian packages of the viewer tests: Mesa's software Vulkan driver (headless Rerun screenshots) and Chromium (the
## web viewer in a real browser); quiet no-op once installed.
VIEWER_DEBS := mesa-vulkan-drivers chromium
viewer-deps:
	@dpkg -s $(VIEWER_DEBS) >/dev/null 2>&1 || \
		(apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq $(VIEWER_DEBS) >/dev/null)

## The tests, plus ruff.
test: $(STAMP) viewer-deps
	$(BIN)/ruff check .
	$(BIN)/python -m pytest

## Speed figures (not timed tests).
bench: $(STAMP)
	$(BIN)/python -m benchmarks

## Mutation testing, not part of CI (CPU heavy; niced): cosmic-ray over the core modules against their fast tests,
## in copies of the tree under build/mutation/; MUTATION_SAMPLE=N tests a seeded N mutants per module (0: all).
MUTATION_SAMPLE ?= 0
mutation: $(STAMP)
	$(BIN)/python -m pip install -q --disable-pip-version-check -r requirements-mutation.txt
	$(BIN)/python mutation/run.py --sample $(MUTATION_SAMPLE)

lint: $(STAMP)
	$(BIN)/ruff check .

clean:
	rm -rf $(VENV) build install log *.egg-info
