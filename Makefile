# Convenience targets; the README's two commands are the scripts themselves.
.PHONY: demo test bench
demo:
	bash scripts/demo.sh
test:
	bash scripts/test.sh
bench:
	bash scripts/bootstrap.sh && .venv/bin/python benchmarks/bench_inference.py
