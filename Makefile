# Two commands on a fresh machine with Python ≥ 3.11 and make:  make demo  /  make test
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
export MPLBACKEND := Agg

.PHONY: demo test lint bench venv clean docs dashboard browser

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e ".[dev]"
	@# compile and cache the kernels once, before anything runs in parallel
	$(BIN)/python -m compileall -q formationlab
	$(BIN)/python -c "import formationlab.simulation, formationlab.envs"
	@# the lanes' and solo's kernels compile on first use: a batch of 8 teams (lanes) and one
	@# team (solo) per law, here once (not once per test worker)
	$(BIN)/python -c "from formationlab.bench import Case, engine_inputs; \
	from formationlab.engine import run_engine; \
	[run_engine(engine_inputs(Case('batch', n_robots=3, batch=b, duration=0.02, log_every=1), law)) \
	 for law in ('coupled', 'passivity', 'saturated') for b in (8, 1)]"
	touch $(STAMP)

venv: $(STAMP)

demo: $(STAMP)
	$(BIN)/formationlab run door-crossing --out runs/demo --animate gif

lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .

# the browser tests need Debian's chromium and chromedriver (installed here when run as root)
browser:
	@command -v chromium >/dev/null && command -v chromedriver >/dev/null || \
	  { [ "$$(id -u)" = 0 ] && apt-get update -q && \
	    DEBIAN_FRONTEND=noninteractive apt-get install -y -q chromium chromium-driver; } || \
	  { echo "install chromium and chromium-driver (Debian) for the browser tests"; exit 1; }

test: lint browser
	$(BIN)/python -m pytest -q -n 2

dashboard: $(STAMP)
	$(BIN)/formationlab dashboard door-crossing

bench: $(STAMP)
	$(BIN)/formationlab bench

# the formation pictures, then the site (mkdocs.yml) into site/: any warning is an error
docs: $(STAMP)
	$(BIN)/python scripts/make_formation_docs.py
	NO_MKDOCS_2_WARNING=1 $(BIN)/mkdocs build --strict --site-dir site

clean:
	rm -rf $(VENV) runs site .pytest_cache .ruff_cache
	find . -name __pycache__ -prune -exec rm -rf {} +
