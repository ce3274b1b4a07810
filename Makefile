# Every target bootstraps the environment (idempotent, fast when done) and then acts.
VENV ?= .venv
PY := $(VENV)/bin/python
export MPLBACKEND ?= Agg

.PHONY: setup demo test bench bench-throughput bench-route lint train-small transfer-study clean-venv

setup:
	@bash tools/bootstrap.sh

demo: setup
	$(PY) -m dtof.demo

test: setup
	$(PY) -m ruff check .
	$(PY) -m ruff format --check .
	$(PY) -m pytest $(PYTEST_ARGS)

train-small: setup
	$(PY) -m trainer.recipes small-cpu

# Issue 26's transfer study: one dataset per look (camera-pipeline features off in turn), the
# small-cpu model trained on each, scored on the real RGB-D dev set (hours on 2 cores; resumable).
transfer-study: setup
	$(PY) -m trainer.transfer_study --docs docs/studies

bench: setup
	$(PY) -m bench.run_all

# Issue 30's throughput table: frames per hour per recipe at 640x480, one and two workers and a
# local two-worker Ray cluster, render and simulate (about an hour on 2 cores; resumable).
bench-throughput: setup
	$(PY) -m bench.throughput --out renders/throughput

# Issue 30's fastest CPU route: Cycles + OIDN against Mitsuba (raw and with OIDN) at equal noise,
# each recipe at 320x240 against its own 512-spp frame (about 40 minutes on 2 cores; resumable).
bench-route: setup
	$(PY) -m bench.renderer_route --out renders/route

lint: setup
	$(PY) -m ruff check .
	$(PY) -m ruff format --check .

clean-venv:
	rm -rf $(VENV)
