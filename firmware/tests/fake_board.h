/* A fake board behind the HAL for the host tests: a settable clock,
 * encoders, e-stop and loop current; it records every output and every byte
 * the core transmits. */
#ifndef HP_FAKE_BOARD_H
#define HP_FAKE_BOARD_H

#include <stddef.h>
#include <stdint.h>

#include "hp_core.h"

typedef struct {
    uint32_t now;
    int32_t enc[HP_MAX_TENDONS];
    uint8_t enc_ok[HP_MAX_TENDONS];
    int16_t motor[HP_MAX_TENDONS];
    uint8_t pump_on;
    uint16_t pump_permille;
    uint8_t vibrators;
    uint16_t loop_ua;
    uint8_t estop;
    uint8_t tx[16384];
    size_t tx_n, tx_read;
    uint8_t seq;       /* the host's next SEQ (fb_configure leaves it at 2) */
    uint8_t keepalive; /* fb_step sends a HEARTBEAT every 50 ms, as the host does */
    /* the platform plant: a stepper counting the pulses it is given, and a
     * limit switch closed at or below switch_pos (plant steps) */
    int32_t plat_pos;     /* where the carriage is, steps (plant frame) */
    int32_t switch_pos;
    uint8_t limit_force;  /* 1: the switch reads active wherever the carriage is */
    int16_t plat_last;    /* the steps of the last control step */
    uint32_t plat_calls;
    int32_t plat_max_jump; /* largest |steps(k) - steps(k-1)| */
    uint8_t pulse_us;
} fake_board_t;

typedef struct {
    uint8_t seq, cmd, len;
    uint8_t payload[HP_MAX_PAYLOAD];
} reply_t;

extern fake_board_t fb;
extern hp_core_t core;

/* Fresh board and core (6 channels, encoders ok at 0, 4 mA loop; the
 * platform carriage at 5000 steps above a switch at 0). */
void fb_reset(void);
/* Encode a host frame, feed it to the core, drain the replies. */
void fb_send(uint8_t seq, uint8_t cmd, const uint8_t *payload, uint8_t len);
void fb_feed(const uint8_t *bytes, size_t n);
/* Next reply frame; returns 0 when none is left (a malformed one fails). */
int fb_reply(reply_t *r);
/* Drop every reply not read yet. */
void fb_discard(void);
/* ms control steps, the clock advancing 1 ms before each; with keepalive
 * set, a HEARTBEAT every 50 ms whose ACK is checked and removed. */
void fb_step(uint32_t ms);

/* Expect the next reply to be ACK/NAK of seq with code/reason. */
void expect_ack(uint8_t seq, uint8_t code, int line);
void expect_nak(uint8_t seq, uint8_t reason, int line);
#define EXPECT_ACK(seq, code) expect_ack(seq, code, __LINE__)
#define EXPECT_NAK(seq, reason) expect_nak(seq, reason, __LINE__)

/* A valid CONFIG payload: n tendons of travel [-100000, 100000], max speed
 * 20000 counts/s, kp 0.25, ki 0, kd 0, output 1000, 1000 Hz, watchdog
 * 200 ms, 16 bar over 16 mA (1 mbar per uA), over 15 bar, runaway
 * 5000 mbar/s, signal loss 3600 uA. Returns the length. */
typedef struct {
    uint8_t n;
    int32_t min_counts, max_counts, max_speed_cps, max_accel_cps2;
    int32_t kp_q16, ki_q16, kd_q16;
    uint16_t output_limit, control_hz, watchdog_ms, full_scale, over, runaway, signal_loss;
} test_cfg_t;
test_cfg_t default_cfg(void);
uint8_t config_payload(uint8_t *out, const test_cfg_t *cfg);
/* HELLO (seq 0) and the default CONFIG (seq 1), replies checked and dropped;
 * the next host SEQ is 2. */
void fb_configure(void);
void fb_configure_with(const test_cfg_t *cfg);
/* SETPOINT payload for the configured n (all tendons the same count if
 * counts is NULL). */
uint8_t setpoint_payload(uint8_t *out, uint32_t index, uint32_t t_ms, uint8_t n,
                         const int32_t *counts, int32_t all, uint16_t pump, uint8_t flags);

#endif
