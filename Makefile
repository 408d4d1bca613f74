# gfnn: `make demo` and `make test` bootstrap .venv/ in the repo root.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo test venv clean bench cli-docs

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip
	$(BIN)/pip install -q torch==2.13.0
	$(BIN)/pip install -q -e '.[dev,onnx,web]'
	touch $(STAMP)

venv: $(STAMP)

demo: $(STAMP)
	$(BIN)/gfnn demo --out demo_out

test: $(STAMP)
	$(BIN)/python -m pytest -q -p no:cacheprovider tests

cli-docs: $(STAMP)
	{ printf '%s\n\n' '<!-- generated from the CLI by `make cli-docs`; tests/test_cli_docs.py fails when it is out of date -->'; \
	  $(BIN)/python -m typer gfnn.cli utils docs --name gfnn; } > docs/cli.md.tmp && mv docs/cli.md.tmp docs/cli.md

clean:
	rm -rf $(VENV) demo_out
