# Entry points; each creates and fills .venv on first use (pinned by constraints.txt).
#   make demo      - the main job: fly the best available policy, print metrics, draw a track
#   make test      - lint (ruff, mypy) and the test suite less its slow tests (minutes)
#   make test-slow - the slow tests only (SIGKILL runs, full re-flies, real ground peers)
#   make test-all  - both (what CI runs: .ci/run)
#   make check-data - fly a fast subset of every shipped number again and compare (CI too)
#   make data      - regenerate the shipped numbers that are not current (minutes to hours)
PYTHON ?= python3
VENV ?= .venv
BIN = $(VENV)/bin
STAMP = $(VENV)/.installed

.PHONY: demo test test-slow test-all lint bench baselines clean check-data data

$(STAMP): pyproject.toml setup.py constraints.txt
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --disable-pip-version-check \
		-c constraints.txt torch==2.13.0
	$(BIN)/python -m pip install --quiet --disable-pip-version-check \
		-c constraints.txt -e ".[test,rl,mavlink,sweep,video]"
# MAVProxy (the ground station of the peer test) without its requirements: those pull
# VTK, OpenCV and pynmeagps; headless it needs only pymavlink, pyserial and numpy.
	$(BIN)/python -m pip install --quiet --disable-pip-version-check \
		--no-deps -c constraints.txt mavproxy==1.8.75
	touch $(STAMP)

demo: $(STAMP)
	$(BIN)/fdm-explorer demo

lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/mypy fdm_explorer

# pytest-xdist: one worker process per CPU (-n auto), each test file on one worker
# (--dist loadfile: a module's fixtures are built once).
XDIST = -n auto --dist loadfile

test: lint
	$(BIN)/pytest -m "not slow" $(XDIST)

test-slow: $(STAMP)
	$(BIN)/pytest -m slow $(XDIST)

# Both in one run, so the workers share the slow files and the quick ones.
test-all: lint
	$(BIN)/pytest $(XDIST)

check-data: $(STAMP)
	$(BIN)/python -m fdm_explorer.reports.regenerate --check

data: $(STAMP)
	$(BIN)/python -m fdm_explorer.reports.regenerate

bench: $(STAMP)
	$(BIN)/python scripts/benchmarks/bench_env.py

baselines: $(STAMP)
	$(BIN)/fdm-explorer baselines --level 3 --target random --episodes 1000 --seed 0 --markdown

clean:
	rm -rf $(VENV) build *.egg-info .pytest_cache .ruff_cache out
