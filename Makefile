# The two README commands:  make render   and   make test
# Each sets up (idempotently) a virtual environment with pinned versions first.
# BLENDER picks the Blender (bpy) version: 5.0 (default) or 5.2.
BLENDER ?= 5.0
ifeq ($(BLENDER),5.0)
  PYTHON ?= $(firstword $(wildcard $(HOME)/.pyenv/versions/3.11*/bin/python3.11) python3.11)
  REQUIREMENTS := requirements.txt
  VENV := .venv
else ifeq ($(BLENDER),5.2)
  PYTHON ?= $(firstword $(wildcard $(HOME)/.pyenv/versions/3.13*/bin/python3.13) python3.13)
  REQUIREMENTS := requirements-5.2.txt
  VENV := .venv-5.2
else
  $(error BLENDER=$(BLENDER) is not supported: use 5.0 or 5.2)
endif
PY     := $(VENV)/bin/python
OUT    ?= out
STAMP  := $(VENV)/.requirements-installed

.PHONY: venv render test test-unit lint zip node-groups osl clean

venv: $(STAMP)

$(STAMP): $(REQUIREMENTS)
	@$(PYTHON) -c "import sys" 2>/dev/null || { echo "error: $(PYTHON) does not run; Blender $(BLENDER)'s bpy needs it (set PYTHON=/path/to/python)"; exit 2; }
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -r $(REQUIREMENTS)
	touch $(STAMP)

# The main job: the Weidlich-Wilkie comparison set with ground truth and metrics.
render: $(STAMP)
	$(PY) scripts/comparison_set.py --out $(OUT)

# The whole suite (unit, bpy and render tiers); pytest exit 5 (no tests) is a failure.
test: $(STAMP)
	$(PY) -m pytest -q tests; rc=$$?; \
	if [ $$rc -eq 5 ]; then echo "error: pytest collected no tests"; exit 1; fi; exit $$rc

test-unit: $(STAMP)
	$(PY) -m pytest -q -m unit tests

lint: $(STAMP)
	$(PY) -m ruff check addon lab scripts tests

# The extension zip, made and validated by Blender's own extension tools.
zip: $(STAMP)
	$(PY) scripts/build_extension.py --out dist

# Regenerate what is generated from the single definitions (each has a staleness test).
osl: $(STAMP)
	$(PY) scripts/generate_osl.py

node-groups: $(STAMP)
	$(PY) scripts/build_node_groups.py

clean:
	rm -rf dist build out .pytest_cache
