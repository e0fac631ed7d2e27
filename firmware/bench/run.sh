#!/bin/sh
# Cycle cost of the core on the ATmega2560 in simavr (needs gcc-avr, avr-libc,
# simavr, libsimavr-dev). Not part of make test. The six-tendon job alone, then
# with the platform axis moving at 4000 and 8000 steps/s (BENCH_PLATFORM_SPS).
set -e
cd "$(dirname "$0")/.."
mkdir -p build/bench
gcc -O2 bench/sim_run.c -o build/bench/sim_run -lsimavr
for sps in 0 4000 8000; do
    elf=build/bench/step_cycles_$sps.elf
    def=""
    [ "$sps" = 0 ] || def="-DBENCH_PLATFORM_SPS=$sps"
    avr-gcc -mmcu=atmega2560 -Os -std=gnu99 -Wall -DHP_MAX_TENDONS=6 $def -Icore core/*.c \
        bench/step_cycles.c -o "$elf"
    echo "== platform at $sps steps/s"
    avr-size -C --mcu=atmega2560 "$elf" | grep -E 'Program|Data'
    ./build/bench/sim_run "$elf" "$(avr-nm "$elf" | awk '/ bench_out$/ {print $1}')"
done
