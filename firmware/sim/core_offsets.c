/* The offsets of the core's fields the harness reads (hoseprint_sim.c, its
 * record of applied indices), as avr-gcc lays hp_core_t out for the board:
 * compiled to assembly only (never linked), each offset an immediate on a
 * marked line that the Makefile turns into a #define of
 * firmware/build/sim/core_offsets.h. The firmware is not changed. */
#include <stddef.h>

#include "hp_core.h"

#define HP_SIM_CONST(name, value) __asm__ volatile("\n@@HP_SIM " #name " %0" : : "n"(value))

void hp_sim_offsets(void);
void hp_sim_offsets(void)
{
    HP_SIM_CONST(HP_SIM_CORE_SIZE, sizeof(hp_core_t)); /* the symbol's size must be this */
    HP_SIM_CONST(HP_SIM_OFF_LAST_APPLIED_INDEX, offsetof(hp_core_t, last_applied_index));
}
