/* What the core needs from a board (docs: firmware/README.md, "HAL contract").
 * The AVR board layer, the host tests' fake board and the in-process sim each
 * fill one of these. All calls come from the core's single context (the main
 * loop); none may block. ctx is passed back unchanged. */
#ifndef HP_HAL_H
#define HP_HAL_H

#include <stdint.h>

typedef struct {
    void *ctx;
    uint8_t n_channels; /* motor + encoder channels the board has (6) */

    /* Free-running millisecond clock (wraps at 2^32). */
    uint32_t (*millis)(void *ctx);
    /* Absolute encoder counts of channels 0 .. n-1; ok[i] = 0 on a read error. */
    void (*read_encoders)(void *ctx, int32_t *counts, uint8_t *ok, uint8_t n);
    /* Signed duty per channel, -1000 .. 1000 per mille (sign = direction). */
    void (*write_motors)(void *ctx, const int16_t *permille, uint8_t n);
    /* Pump enable and speed 0 .. 1000 per mille of full scale. */
    void (*write_pump)(void *ctx, uint8_t enable, uint16_t permille);
    /* Vibrators: bit 0 vibrator 1, bit 1 vibrator 2. */
    void (*write_vibrators)(void *ctx, uint8_t mask);
    /* Pressure transducer loop current in microamperes. */
    uint16_t (*read_loop_current_ua)(void *ctx);
    /* 1 while the e-stop input is active (pressed, or its wire is broken). */
    uint8_t (*read_estop)(void *ctx);
    /* Offer one byte to the UART; returns 1 if taken, 0 if busy (try later). */
    uint8_t (*uart_tx_byte)(void *ctx, uint8_t byte);
    /* Optional, NULL: not called. The job clock reached set-point `index` and
     * the core applied it (called in index order, once per set-point, from
     * hp_core_control_step; the sim's record of what the board applied). */
    void (*applied)(void *ctx, uint32_t index);
} hp_hal_t;

#endif
