# The two entry points the README opens with. Each sets everything up (idempotent, fast
# when nothing changed) and then runs.
PY := .venv/bin/python

.PHONY: setup demo test bench docs clean

setup:
	@bash scripts/setup.sh

demo: setup
	@bash scripts/demo.sh

test: setup
	@$(PY) -m pytest -q $(PYTEST_ARGS)

bench: setup
	@for f in bench/speed/*_speed.py; do echo "== $$f"; $(PY) $$f || exit 1; done

# The Python API's reference (pdoc, the docs extra, installed if missing) into docs/api/; a
# docstring that lacks a section, or a pdoc warning, fails it (scripts/api_docs.py).
docs: setup
	@$(PY) -c "import pdoc" 2>/dev/null || $(PY) -m pip install -q -e ".[docs]"
	@$(PY) scripts/api_docs.py docs/api

clean:
	rm -rf out .pytest_cache .hypothesis build
