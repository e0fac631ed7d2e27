/* A fake board behind the HAL for the host tests: a settable clock,
 * encoders, e-stop and loop current; it records every output and every byte
 * the core transmits. With plant = 1 the encoders follow the motors (a
 * capstan turning at duty x plant_cpms counts per ms, plus a load duty that
 * pays the tendon out), so that a test can jam a tendon, invert a motor,
 * overload it or freeze its encoder. */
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
    uint8_t brake;         /* the brake output: 1 engaged */
    uint32_t brake_writes;
    /* hal.lock / unlock: held now, times taken, a lock taken while held (a bug) */
    uint8_t locked;
    uint32_t locks, nested_locks;
    /* the plant (plant = 1): per tendon, position in counts */
    uint8_t plant;
    double pos[HP_MAX_TENDONS];
    double plant_cpms;                 /* counts per ms at 1000 per mille (default 3.6) */
    double load_permille[HP_MAX_TENDONS]; /* the duty a tension takes off, paying out */
    uint8_t jam[HP_MAX_TENDONS];       /* 1: the capstan does not turn */
    uint8_t inverted[HP_MAX_TENDONS];  /* 1: the motor is wired backwards */
    uint8_t stuck[HP_MAX_TENDONS];     /* 1: the encoder answers its last count, the capstan turns */
    uint8_t brake_holds;               /* 1: an engaged brake stops the capstan */
    uint32_t us_extra;                 /* added to the microsecond clock (a long step) */
    uint32_t us_tick;                  /* added to us_extra at every read of it */
    uint8_t rt_seq;                    /* SEQ of the next real-time command */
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
/* The plant on, every tendon at `at` counts. */
void fb_plant(double at);
/* 1 when every motor is at 0, the pump and the vibrators off and the brake engaged. */
int fb_deenergised(void);
/* A real-time command (ESTOP, HOLD, CLEAR) with SEQ seq; returns its reason
 * (0 done), -1 when no RT_REPLY of it came. */
int fb_realtime(uint8_t seq, uint8_t cmd);
/* The same with the next rt_seq. */
int fb_rt(uint8_t cmd);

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
    /* the safety block: counts per rev 4096, 14 turn bits, flags 0, 46 019 nm a
     * count, 50 L/min, hold limit 1000, and detectors that never fire within a
     * test (65 535 ms, and the largest distances allowed) unless a test sets them */
    uint16_t counts_per_rev;
    uint8_t turn_bits, sflags;
    uint32_t nm_per_count;
    uint16_t pump_dlpm, hold_limit, following_counts, following_ms, stall_counts, stall_ms;
    uint16_t runaway_counts, encoder_step;
    uint8_t bad_reads;
    uint16_t tension_full, tension_limit;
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
