/* Compile-time sizes of the core. Every buffer is fixed; the board may
 * override these with -D. */
#ifndef HP_LIMITS_H
#define HP_LIMITS_H

#ifndef HP_MAX_TENDONS
#define HP_MAX_TENDONS 8u /* protocol maximum of n_tendons */
#endif
#ifndef HP_QUEUE_CAPACITY
#define HP_QUEUE_CAPACITY 64u /* set-points; 1.3 s at 50 per second */
#endif
#ifndef HP_TX_BUFFER
#define HP_TX_BUFFER 512u /* > 16 ACKs + several STATUS replies */
#endif
#ifndef HP_CONTROL_HZ_MAX
#define HP_CONTROL_HZ_MAX 1000u /* six loops take ~13 000 of a 16 MHz AVR's 16 000 cycles/ms */
#endif
#define HP_DEFAULT_WATCHDOG_MS 200u
#ifndef HP_PLATFORM_SPS_MAX
#define HP_PLATFORM_SPS_MAX 10000 /* platform steps/s: two timer interrupts a step on the AVR */
#endif

#endif
