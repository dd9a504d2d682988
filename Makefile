# Two commands do all set-up: `make reproduce` and `make test`. Both create .venv/ if needed.
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed-dev

.PHONY: test test-fast reproduce install bench lint docs clean

$(PY):
	$(PYTHON) -m venv $(VENV)

$(STAMP): pyproject.toml | $(PY)
	@# ffmpeg (Debian) writes .mp4 animations; everything else comes from PyPI
	@command -v ffmpeg >/dev/null 2>&1 || { command -v apt-get >/dev/null 2>&1 && \
	  (apt-get update -qq && apt-get install -y -qq ffmpeg >/dev/null) || \
	  echo "warning: ffmpeg not installed; .mp4 animations unavailable (gif/html work)"; }
	@# chromium + chromium-driver (Debian) run the explorer's browser test; without them it skips
	@{ command -v chromium >/dev/null 2>&1 && command -v chromedriver >/dev/null 2>&1; } || \
	  { command -v apt-get >/dev/null 2>&1 && \
	  (apt-get update -qq && apt-get install -y -qq chromium chromium-driver >/dev/null) || \
	  echo "warning: chromium not installed; the explorer's browser test will be skipped"; }
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -e ".[dev]"
	@# compile and cache the engine's kernels now, so that no first run waits for the compiler
	$(VENV)/bin/sleighsync warm
	touch $(STAMP)

install: $(STAMP)

# both cores (pytest-xdist): the slow tests (the docs build, the wheel, a reproduction) overlap
test: $(STAMP)
	$(PY) -m pytest -q -n 2

# the inner loop: everything but the tests marked slow (under a minute on 2 cores, warm)
test-fast: $(STAMP)
	$(PY) -m pytest -q -m "not slow" -n 2

reproduce: $(STAMP)
	$(VENV)/bin/sleighsync reproduce --out results --model all

bench: $(STAMP)
	$(PY) benchmarks/bench_ensemble.py
	$(PY) benchmarks/bench_animate.py
	$(PY) benchmarks/bench_atlas.py

lint: $(STAMP)
	$(VENV)/bin/ruff check src tests benchmarks

# the documentation site, into site/: API reference from the docstrings, the tutorial notebooks
# executed; --strict makes a broken link, a missing reference or a failing cell an error
docs: $(STAMP)
	NO_MKDOCS_2_WARNING=1 $(VENV)/bin/mkdocs build --strict

clean:
	rm -rf $(VENV) .pytest_cache site
