# The two commands of the README: `make demo` and `make test`. Both set up first (scripts/setup.sh): the demo
# with the base install, the tests with every optional extra the suite exercises.
VENV ?= .venv
JOBS ?= 2
TEST_EXTRAS ?= test,ifc,learn,dask,gpu

.PHONY: setup setup-test demo lint test test-fast bench clean

setup:
	@bash scripts/setup.sh

setup-test:
	@EXTRAS=$(TEST_EXTRAS) bash scripts/setup.sh

demo: setup
	$(VENV)/bin/somgen demo --out demo-out

lint: setup-test
	$(VENV)/bin/ruff check src
	$(VENV)/bin/mypy

# Everything: the checks, then every test (slow ones included).
test: lint
	$(VENV)/bin/python -m pytest -n $(JOBS) -q

# The edit loop: no checks and no tests marked slow.
test-fast: setup-test
	$(VENV)/bin/python -m pytest -n $(JOBS) -q -m "not slow"

bench: setup-test
	for f in benchmarks/bench_*.py; do $(VENV)/bin/python $$f || exit 1; done

clean:
	rm -rf demo-out .pytest_cache
