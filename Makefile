# Two entry points: `make run` (paper reproduction) and `make test` (test suite).
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP_RUN := $(VENV)/.installed-run
STAMP_DEV := $(VENV)/.installed-dev
STAMP_CAMPAIGN := $(VENV)/.installed-campaign

.PHONY: run test lint bench campaign clean

# The model's generated functions are compiled C when a compiler works (aeromanip.modelling.codegen);
# without one they fall back to plain Python, 10-30x slower per call. Install gcc where apt can.
$(BIN)/python:
	@command -v $(CC) >/dev/null 2>&1 || { echo "no C compiler ($(CC)): installing gcc"; \
	  (apt-get install -y -q gcc >/dev/null 2>&1 || (apt-get update -q && apt-get install -y -q gcc)) \
	  || echo "warning: gcc not installed; generated model functions will run as plain Python"; }
	$(PY) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip

# Seeing runs: MuJoCo renders offscreen through EGL or, failing that, OSMesa (libosmesa6); the browser test
# of report.html drives Debian's chromium (Playwright cannot download its own browser here). Best effort:
# without them the videos are skipped with one line and the browser test is skipped.
SYSTEM_PKGS_RUN := libegl1 libosmesa6
SYSTEM_PKGS_DEV := $(SYSTEM_PKGS_RUN) chromium
define apt_install
	@missing=$$(for p in $(1); do dpkg -s $$p >/dev/null 2>&1 || echo $$p; done); \
	if [ -n "$$missing" ]; then echo "installing $$missing"; \
	  (apt-get install -y -q $$missing >/dev/null 2>&1 || (apt-get update -q >/dev/null && \
	   apt-get install -y -q $$missing >/dev/null)) || echo "warning: could not install $$missing"; fi
endef

$(STAMP_RUN): pyproject.toml | $(BIN)/python
	$(call apt_install,$(SYSTEM_PKGS_RUN))
	$(BIN)/pip install -q -e ".[viz,nmpc]"
	touch $@

$(STAMP_DEV): pyproject.toml | $(BIN)/python
	$(call apt_install,$(SYSTEM_PKGS_DEV))
	$(BIN)/pip install -q -e ".[dev,sweep,viz,nmpc]"
	touch $@ $(STAMP_RUN)

run: $(STAMP_RUN)
	$(BIN)/aeromanip reproduce --out results/paper --readme README.md --controllers lpv-mpc,ertf,geometric,lpv-mpc-notube,lpv-mpc-noterminal,lpv-mpc-exact,lpv-mpc-nolag,ertf-fd,ertf-terminal,nmpc,nmpc-converged

$(STAMP_CAMPAIGN): pyproject.toml | $(BIN)/python
	$(BIN)/pip install -q -e ".[campaign]"
	touch $@ $(STAMP_RUN)

# The shipped robustness campaign (320 runs of 20 s) on a LocalCluster, one worker per core; rerunning
# resumes (complete runs are kept) and rewrites the table and report. See docs/campaigns.md.
campaign: $(STAMP_CAMPAIGN)
	$(BIN)/aeromanip campaign configs/campaigns/robustness.toml --out results/campaigns/robustness --resume
	$(BIN)/python -m aeromanip.reporting.readme results/campaigns/robustness --campaign --readme README.md

test: $(STAMP_DEV)
	$(BIN)/python -m pytest -q

lint: $(STAMP_DEV)
	$(BIN)/ruff check src tests benchmarks
	$(BIN)/ruff format --check src tests benchmarks

bench: $(STAMP_RUN)
	for b in benchmarks/bench_*.py; do $(BIN)/python $$b; done

clean:
	rm -rf $(VENV) build *.egg-info .pytest_cache
