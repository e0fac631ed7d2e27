# Two entry points: `make demo` (set up + run the main job) and `make test` (set up + all tests).
# Both create their own virtual environment in .venv from a machine that has only Python 3.11+.

PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed-stamp

.PHONY: demo test lint bench clean firmware-test firmware-host-lib

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --disable-pip-version-check -e ".[test]"
	touch $(STAMP)

demo: $(STAMP)
	$(BIN)/hoseprint demo -o out/demo

lint: $(STAMP)
	$(BIN)/ruff check src tests bench examples
	$(BIN)/lint-imports --no-cache

test: $(STAMP) lint firmware-test
	$(BIN)/python -m pytest -q

# The board's portable C core (firmware/core) and its host tests: the system
# gcc only, no AVR toolchain. The sanitizers are used where this gcc has them.
FW_CC     ?= gcc
FW_CFLAGS := -std=c99 -Wall -Wextra -Werror -pedantic -g
FW_SAN    := $(shell echo 'int main(void){return 0;}' | $(FW_CC) -fsanitize=address,undefined \
               -x c - -o /dev/null 2>/dev/null && echo -fsanitize=address,undefined -fno-omit-frame-pointer)
FW_HOST   := firmware/build/host
FW_CORE   := $(wildcard firmware/core/*.c)
FW_TESTS  := $(wildcard firmware/tests/*.c)
FW_HDRS   := $(wildcard firmware/core/*.h firmware/tests/*.h)

firmware-test: $(FW_HOST)/test_core
	$(FW_HOST)/test_core

$(FW_HOST)/test_core: $(FW_CORE) $(FW_TESTS) $(FW_HDRS)
	mkdir -p $(FW_HOST)
	$(FW_CC) $(FW_CFLAGS) -O1 $(FW_SAN) -Ifirmware/core -Ifirmware/tests $(FW_CORE) $(FW_TESTS) -lm -o $@

# The same core as a shared library, for the in-process sim board (ctypes/cffi).
firmware-host-lib: $(FW_HOST)/libhpcore.so

$(FW_HOST)/libhpcore.so: $(FW_CORE) $(FW_HDRS)
	mkdir -p $(FW_HOST)
	$(FW_CC) $(FW_CFLAGS) -O2 -fPIC -shared -Ifirmware/core $(FW_CORE) -o $@

bench: $(STAMP)
	for f in bench/bench_*.py; do $(BIN)/python $$f || exit 1; done

clean:
	rm -rf $(VENV) out .pytest_cache .ruff_cache firmware/build
