#!/bin/sh
# Cycle cost of the core on the ATmega2560 in simavr (needs gcc-avr, avr-libc,
# simavr, libsimavr-dev). Not part of make test.
set -e
cd "$(dirname "$0")/.."
mkdir -p build/bench
avr-gcc -mmcu=atmega2560 -Os -std=gnu99 -Wall -Icore core/*.c bench/step_cycles.c \
    -o build/bench/step_cycles.elf
avr-size -C --mcu=atmega2560 build/bench/step_cycles.elf | grep -E 'Program|Data'
gcc -O2 bench/sim_run.c -o build/bench/sim_run -lsimavr
./build/bench/sim_run build/bench/step_cycles.elf \
    "$(avr-nm build/bench/step_cycles.elf | awk '/ bench_out$/ {print $1}')"
