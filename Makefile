# The two commands of the README: `make demo` and `make test`. Both set up first (scripts/setup.sh).
VENV ?= .venv
JOBS ?= 2

.PHONY: setup demo test bench clean

setup:
	@bash scripts/setup.sh

demo: setup
	$(VENV)/bin/somgen demo --out demo-out

test: setup
	$(VENV)/bin/python -m pytest -n $(JOBS) -q

bench: setup
	for f in benchmarks/bench_*.py; do $(VENV)/bin/python $$f || exit 1; done

clean:
	rm -rf demo-out .pytest_cache
