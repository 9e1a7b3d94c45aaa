# The commands of the README. Each does all the set-up first (idempotent, quick when done).
.PHONY: setup demo test check bench clean

setup:
	@bash tools/setup.sh

demo: setup
	.venv/bin/craneval paper --out out/paper --force

test: setup
	.venv/bin/python -m pytest -q

# The fast tier: the suite without the tests marked slow (full-resolution renders, sweeps, the
# paper job). `make test` stays the whole suite, and it is what CI runs.
check: setup
	.venv/bin/python -m pytest -q -m "not slow"

bench: setup
	.venv/bin/craneval bench

clean:
	rm -rf out .pytest_cache
