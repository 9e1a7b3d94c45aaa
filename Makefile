# The two commands of the README. Both do all the set-up first (idempotent, quick when done).
.PHONY: setup demo test bench clean

setup:
	@bash tools/setup.sh

demo: setup
	.venv/bin/craneval paper --out out/paper --force

test: setup
	.venv/bin/python -m pytest -q

bench: setup
	.venv/bin/craneval bench

clean:
	rm -rf out .pytest_cache
