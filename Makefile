# Two entry points; each creates and fills .venv on first use (pinned by constraints.txt).
#   make demo   - the main job: fly the best available policy, print metrics, draw a track
#   make test   - lint (ruff) and the test suite
PYTHON ?= python3
VENV ?= .venv
BIN = $(VENV)/bin
STAMP = $(VENV)/.installed

.PHONY: demo test lint bench baselines clean

$(STAMP): pyproject.toml setup.py constraints.txt
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --disable-pip-version-check \
		-c constraints.txt torch==2.13.0
	$(BIN)/python -m pip install --quiet --disable-pip-version-check \
		-c constraints.txt -e ".[test,rl,mavlink,sweep]"
# MAVProxy (the ground station of the peer test) without its requirements: those pull
# VTK, OpenCV and pynmeagps; headless it needs only pymavlink, pyserial and numpy.
	$(BIN)/python -m pip install --quiet --disable-pip-version-check \
		--no-deps -c constraints.txt mavproxy==1.8.75
	touch $(STAMP)

demo: $(STAMP)
	$(BIN)/fdm-explorer demo

lint: $(STAMP)
	$(BIN)/ruff check .

test: lint
	$(BIN)/pytest

bench: $(STAMP)
	$(BIN)/python scripts/bench_env.py

baselines: $(STAMP)
	$(BIN)/fdm-explorer baselines --level 3 --target random --episodes 1000 --seed 0 --markdown

clean:
	rm -rf $(VENV) build *.egg-info .pytest_cache .ruff_cache out
