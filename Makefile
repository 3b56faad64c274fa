# The habits of the project in one place. Every target runs from the root of the checkout.
#   make test    install the package with its test extras, then the Python and Rust suites
#   make lint    the checks CI runs after the tests: ruff, ruff format, mypy, stubtest, cargo fmt, clippy,
#                the C header's drift (cbindgen --verify)
#   make fmt     rewrite the sources in the house format (ruff format, cargo fmt)
#   make bench   the criterion benches and the peer comparison (benches/README.md)
#   make fingerprint   one hash over a fixed set of runs: unchanged by a refactor that must not change numbers

PY ?= python
PYSRC = python tests benches examples

.PHONY: test lint fmt bench fingerprint reproduce

test:
	pip install '.[test]' && $(PY) -m pytest -q && cargo test -q

lint:
	ruff check $(PYSRC)
	ruff format --check $(PYSRC)
	$(PY) -m mypy
	$(PY) -m mypy.stubtest suspension._core --allowlist stubtest-allowlist.txt
	cargo fmt --check
	cargo clippy -q --all-targets -- -D warnings
	cargo clippy -q --all-targets --features python -- -D warnings
	cargo clippy -q --lib --no-default-features -- -D warnings
	@# the C header must be what cbindgen makes of rust/capi.rs (installed on first use)
	command -v cbindgen >/dev/null || cargo install cbindgen --locked --version 0.29.4
	cbindgen -q --config cbindgen.toml --crate suspension --output python/suspension/fmi/suspension.h --verify

fmt:
	ruff format $(PYSRC)
	ruff check --fix $(PYSRC)
	cargo fmt

bench:
	cargo bench --bench core
	cargo bench --bench batch
	$(PY) benches/compare.py

fingerprint:
	$(PY) benches/fingerprint.py

reproduce:
	pip install . && suspension reproduce --out results/
