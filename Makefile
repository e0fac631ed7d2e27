# Two entry points: `make demo` (set up + run the main job) and `make test` (set up + all tests).
# Both create their own virtual environment in .venv from a machine that has only Python 3.11+.

PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed-stamp

.PHONY: demo test lint bench clean firmware-test firmware-host-lib firmware simavr-harness avr-toolchain simavr-dev chromium

$(STAMP): pyproject.toml setup.py
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --disable-pip-version-check -e ".[test]"
	touch $(STAMP)

demo: $(STAMP)
	$(BIN)/hoseprint demo -o out/demo

lint: $(STAMP)
	$(BIN)/ruff check src tests bench examples setup.py
	$(BIN)/lint-imports --no-cache

test: $(STAMP) lint firmware-test firmware simavr-harness chromium
	$(BIN)/python -m pytest -q

# The board's portable C core (firmware/core) and its host tests: the system
# gcc only, no AVR toolchain. The sanitizers are used where this gcc has them.
FW_CC     ?= gcc
include firmware/host_flags.mk
FW_SAN    := $(shell echo 'int main(void){return 0;}' | $(FW_CC) -fsanitize=address,undefined \
               -x c - -o /dev/null 2>/dev/null && echo -fsanitize=address,undefined -fno-omit-frame-pointer)
FW_HOST   := firmware/build/host
FW_CORE   := $(wildcard firmware/core/*.c)
FW_TESTS  := $(wildcard firmware/tests/*.c)
FW_HDRS   := $(wildcard firmware/core/*.h firmware/tests/*.h)
GOLDEN    := docs/golden_frames.tsv

firmware-test: $(FW_HOST)/test_core
	$(FW_HOST)/test_core

# the golden frames are read at run time from the one data file (docs/golden_frames.tsv)
$(FW_HOST)/test_core: $(FW_CORE) $(FW_TESTS) $(FW_HDRS) $(GOLDEN)
	mkdir -p $(FW_HOST)
	$(FW_CC) $(FW_CFLAGS) -O1 $(FW_SAN) -Ifirmware/core -Ifirmware/tests \
	  -DHP_GOLDEN_FILE='"$(CURDIR)/$(GOLDEN)"' $(FW_CORE) $(FW_TESTS) -lm -o $@

# The same core as a shared library, for the in-process sim board (ctypes), where the
# package loads it; `pip install` builds the same file with the same flags (setup.py).
CORE_LIB := src/hoseprint/drive/sim/native/libhpcore.so
firmware-host-lib: $(CORE_LIB)

$(CORE_LIB): $(FW_CORE) $(FW_HDRS) firmware/host_flags.mk
	mkdir -p $(dir $@)
	$(FW_CC) $(FW_CFLAGS) $(FW_LIB_FLAGS) -Ifirmware/core $(FW_CORE) -o $@

# The ATmega2560 firmware: the core + firmware/board/avr. Installs gcc-avr and
# avr-libc from Debian when avr-gcc is missing; fails when flash > 90 % of
# 256 KiB or static RAM (.data + .bss) > 75 % of 8 KiB.
AVR_CC     := avr-gcc
AVR_FLAGS  := -mmcu=atmega2560 -DF_CPU=16000000UL -DHP_MAX_TENDONS=6 -Os -std=gnu99 \
              -Wall -Wextra -Werror -ffunction-sections -fdata-sections -Wl,--gc-sections
FW_BUILD   := firmware/build
FW_BOARD   := $(wildcard firmware/board/avr/*.c)
FW_BHDRS   := $(wildcard firmware/board/avr/*.h)
SUDO       := $(shell [ "$$(id -u)" = 0 ] || echo sudo)
APT_UPDATED := $(FW_BUILD)/.apt-updated

$(APT_UPDATED):
	mkdir -p $(FW_BUILD)
	$(SUDO) apt-get update
	touch $@

avr-toolchain:
	@command -v $(AVR_CC) >/dev/null && [ -f /usr/lib/avr/include/avr/io.h ] || { \
	  $(MAKE) --no-print-directory $(APT_UPDATED) && \
	  $(SUDO) env DEBIAN_FRONTEND=noninteractive apt-get install -y gcc-avr avr-libc; }

firmware: avr-toolchain $(FW_BUILD)/hoseprint.hex
	@avr-size $(FW_BUILD)/hoseprint.elf | awk 'NR == 2 { \
	  flash = $$1 + $$2; ram = $$2 + $$3; \
	  printf "flash %d B of 262144 (%.1f %%), static RAM %d B of 8192 (%.1f %%)\n", \
	    flash, 100 * flash / 262144, ram, 100 * ram / 8192; \
	  if (flash > 0.90 * 262144) { print "flash over 90 %"; exit 1 } \
	  if (ram > 0.75 * 8192) { print "static RAM over 75 %"; exit 1 } }'

$(FW_BUILD)/hoseprint.elf: $(FW_CORE) $(FW_BOARD) $(FW_HDRS) $(FW_BHDRS)
	@command -v $(AVR_CC) >/dev/null || $(MAKE) --no-print-directory avr-toolchain
	mkdir -p $(FW_BUILD)
	$(AVR_CC) $(AVR_FLAGS) -Ifirmware/core -Ifirmware/board/avr $(FW_CORE) $(FW_BOARD) -o $@

$(FW_BUILD)/hoseprint.hex: $(FW_BUILD)/hoseprint.elf
	avr-objcopy -O ihex -R .eeprom $< $@

# The simavr harness (firmware/sim): the ELF in libsimavr, UART0 on a pty, a plant.
simavr-dev:
	@[ -f /usr/include/simavr/sim_avr.h ] && [ -f /usr/lib/x86_64-linux-gnu/libsimavr.a -o -n "$$(ls /usr/lib/*/libsimavr.* 2>/dev/null)" ] || { \
	  $(MAKE) --no-print-directory $(APT_UPDATED) && \
	  $(SUDO) env DEBIAN_FRONTEND=noninteractive apt-get install -y simavr libsimavr-dev; }

simavr-harness: simavr-dev $(FW_BUILD)/sim/hoseprint_sim

$(FW_BUILD)/sim/hoseprint_sim: firmware/sim/hoseprint_sim.c $(wildcard firmware/sim/*.h) \
  $(FW_BUILD)/sim/core_offsets.h firmware/core/hp_proto.h
	mkdir -p $(FW_BUILD)/sim
	$(FW_CC) -std=gnu99 -O2 -Wall -Wextra -Werror -I$(FW_BUILD)/sim -Ifirmware/core \
	  firmware/sim/hoseprint_sim.c -o $@ -lsimavr -lutil -lm

# Where the core's fields the harness reads lie in the board's hp_core_t, as
# avr-gcc lays it out (firmware/sim/core_offsets.c, compiled to assembly only)
$(FW_BUILD)/sim/core_offsets.h: firmware/sim/core_offsets.c $(FW_HDRS) $(FW_BHDRS)
	@command -v $(AVR_CC) >/dev/null || $(MAKE) --no-print-directory avr-toolchain
	mkdir -p $(FW_BUILD)/sim
	$(AVR_CC) $(filter-out -Wl%,$(AVR_FLAGS)) -Ifirmware/core -Ifirmware/board/avr -S -o - $< \
	  | sed -n 's/^@@HP_SIM \([A-Z_]*\) \([0-9]*\)$$/#define \1 \2u/p' > $@.tmp
	@[ "$$(wc -l < $@.tmp)" -eq 2 ] || { echo "$@: expected 2 offsets"; cat $@.tmp; exit 1; }
	mv $@.tmp $@

# Headless Chromium for the viewer's browser tests (tests/test_viewer_browser.py): Debian's
# chromium, installed when missing (WebGL runs on its bundled SwiftShader; nothing else).
chromium:
	@command -v chromium >/dev/null || { \
	  $(MAKE) --no-print-directory $(APT_UPDATED) && \
	  $(SUDO) env DEBIAN_FRONTEND=noninteractive apt-get install -y chromium; }

bench: $(STAMP)
	for f in bench/bench_*.py; do $(BIN)/python $$f || exit 1; done

clean:
	rm -rf $(VENV) out .pytest_cache .ruff_cache firmware/build $(CORE_LIB) build dist
