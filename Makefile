# The two README commands:  make render   and   make test
# Each sets up (idempotently) a virtual environment with pinned versions first.
PYTHON ?= python3.11
VENV   := .venv
PY     := $(VENV)/bin/python
OUT    ?= out
STAMP  := $(VENV)/.requirements-installed

.PHONY: venv render demo test test-unit lint zip clean

venv: $(STAMP)

$(STAMP): requirements.txt
	@command -v $(PYTHON) >/dev/null || { echo "error: $(PYTHON) not found; bpy 5.0.1 needs CPython 3.11 (set PYTHON=/path/to/python3.11)"; exit 2; }
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -r requirements.txt
	touch $(STAMP)

# The main job: the Weidlich-Wilkie comparison set with ground truth and metrics.
render: $(STAMP)
	$(PY) scripts/comparison_set.py --out $(OUT)

# A small sheet of the Lama base nodes and the four layer modes.
demo: $(STAMP)
	$(PY) scripts/demo_sheet.py --out $(OUT)

# The whole suite (unit, bpy and render tiers); pytest exit 5 (no tests) is a failure.
test: $(STAMP)
	$(PY) -m pytest -q tests; rc=$$?; \
	if [ $$rc -eq 5 ]; then echo "error: pytest collected no tests"; exit 1; fi; exit $$rc

test-unit: $(STAMP)
	$(PY) -m pytest -q -m unit tests

lint: $(STAMP)
	$(PY) -m ruff check addon scripts tests

zip: $(STAMP)
	$(PY) scripts/build_extension.py --out dist

clean:
	rm -rf dist build out .pytest_cache
