# Two commands do all set-up: `make reproduce` and `make test`. Both create .venv/ if needed:
# `make reproduce` installs what the package needs to run, `make test` adds the dev extras.
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
RUN    := $(VENV)/.installed
DEV    := $(VENV)/.installed-dev

.PHONY: test test-fast reproduce install install-dev bench lint docs clean

$(PY):
	$(PYTHON) -m venv $(VENV)

# the package and its runtime dependencies; ffmpeg (Debian) writes .mp4 animations
$(RUN): pyproject.toml | $(PY)
	@command -v ffmpeg >/dev/null 2>&1 || { command -v apt-get >/dev/null 2>&1 && \
	  (apt-get update -qq && apt-get install -y -qq ffmpeg >/dev/null) || \
	  echo "warning: ffmpeg not installed; .mp4 animations unavailable (gif/html work)"; }
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -e .
	@# compile and cache the engine's kernels now, so that no first run waits for the compiler
	$(VENV)/bin/sleighsync warm
	touch $(RUN)

# the dev extras (tests, docs, explorer, symbolic); chromium + chromium-driver (Debian) run the
# explorer's browser test, which skips without them
$(DEV): $(RUN)
	@{ command -v chromium >/dev/null 2>&1 && command -v chromedriver >/dev/null 2>&1; } || \
	  { command -v apt-get >/dev/null 2>&1 && \
	  (apt-get update -qq && apt-get install -y -qq chromium chromium-driver >/dev/null) || \
	  echo "warning: chromium not installed; the explorer's browser test will be skipped"; }
	$(PY) -m pip install -q -e ".[dev]"
	touch $(DEV)

install: $(RUN)

install-dev: $(DEV)

# both cores (pytest-xdist): the slow tests (the docs build, the wheel, a reproduction) overlap
test: $(DEV)
	$(PY) -m pytest -q -n 2

# the inner loop: everything but the tests marked slow (under a minute on 2 cores, warm)
test-fast: $(DEV)
	$(PY) -m pytest -q -m "not slow" -n 2

reproduce: $(RUN)
	$(VENV)/bin/sleighsync reproduce --out results --model all

bench: $(RUN)
	$(PY) benchmarks/bench_ensemble.py
	$(PY) benchmarks/bench_animate.py
	$(PY) benchmarks/bench_atlas.py

lint: $(DEV)
	$(VENV)/bin/ruff check src tests benchmarks

# the documentation site, into site/: API reference from the docstrings, the tutorial notebooks
# executed; --strict makes a broken link, a missing reference or a failing cell an error
docs: $(DEV)
	NO_MKDOCS_2_WARNING=1 $(VENV)/bin/mkdocs build --strict

clean:
	rm -rf $(VENV) .pytest_cache site
