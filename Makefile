# The two entry points the README opens with. Each sets everything up (idempotent, fast
# when nothing changed) and then runs.
PY := .venv/bin/python

.PHONY: setup demo test bench clean

setup:
	@bash scripts/setup.sh

demo: setup
	@bash scripts/demo.sh

test: setup
	@$(PY) -m pytest -q $(PYTEST_ARGS)

bench: setup
	@for f in bench/speed/*_speed.py; do echo "== $$f"; $(PY) $$f || exit 1; done

clean:
	rm -rf out .pytest_cache .hypothesis build
