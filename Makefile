# Two commands on a fresh machine:  `make demo` (install + main job on the bundled scenes)
# and `make test` (install + test suite).  Both create the virtual environment .venv from the lock
# requirements/test.lock (exact versions with hashes), so every machine judges the code with the
# same tools; `make lock` refreshes the lock (see the README, "The locked test environment").
PYTHON ?= python3
VENV   ?= .venv
BIN    := $(VENV)/bin
OUT    ?= out
LOCK   := requirements/test.lock

.PHONY: install system-deps demo test bench docs lock clean

# The locked packages first (hash-checked, nothing else resolved), then wtrace itself, editable,
# built by the locked setuptools (no build isolation, so nothing unlocked is fetched).
$(VENV)/.installed: pyproject.toml $(LOCK)
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --require-hashes --no-deps -r $(LOCK)
	$(BIN)/python -m pip install -q --no-deps --no-build-isolation -e .
	touch $@

install: $(VENV)/.installed

# Re-resolve the newest versions that pyproject.toml allows (the exact pins of the code-judging tools
# stay as written: bump them there first), for every platform and Python >= 3.11, with hashes.
lock: install
	$(BIN)/uv pip compile pyproject.toml requirements/lock.in --extra test --extra bench --extra dist \
	  --universal --python-version 3.11 --generate-hashes --upgrade --quiet \
	  --custom-compile-command 'make lock' -o $(LOCK)

# Headless OpenGL for pyvista (EGL + Mesa); installed with apt when we are root and it is missing.
system-deps:
	@if ! ldconfig -p 2>/dev/null | grep -q 'libEGL.so.1'; then \
	  if [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null; then \
	    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq libegl1 libgl1-mesa-dri >/dev/null; \
	  else echo "note: libEGL not found; install libegl1 libgl1-mesa-dri for PNG maps and viz tests"; fi; \
	fi

demo: install system-deps
	$(BIN)/wtrace info bunny
	$(BIN)/wtrace coherence bunny --order hilbert --out $(OUT)/bunny
	$(BIN)/wtrace render bunny --size 256 256 --out $(OUT)/bunny/render.png
	$(BIN)/wtrace table1 --out $(OUT)/table1

test: install system-deps
	$(BIN)/python -m pytest -q

# The API reference (pdoc) into docs/api/ (not committed); the test suite builds it too.
docs: install
	$(BIN)/python docs/build_api.py docs/api

bench: install system-deps
	$(BIN)/wtrace bench --out $(OUT)/bench

clean:
	rm -rf $(VENV) $(OUT) .pytest_cache .mypy_cache docs/api *.egg-info
