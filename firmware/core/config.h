/* The CONFIG payload (docs/protocol.md, "Configuration payload"): decoding
 * and validation. A configuration is taken whole or not at all. */
#ifndef HP_CONFIG_H
#define HP_CONFIG_H

#include <stdint.h>

#include "hp_limits.h"

typedef struct {
    int32_t min_counts, max_counts;
    int32_t max_speed_cps, max_accel_cps2;
} hp_tendon_cfg_t;

/* The optional platform axis (a stepper on a leadscrew, homed to a limit
 * switch): docs/protocol.md, "The platform axis". present = 0: no axis. */
typedef struct {
    uint8_t present;
    uint8_t flags;                 /* HP_PCFG_* */
    int32_t min_steps, max_steps;  /* travel, absolute steps */
    int32_t home_steps;            /* where the limit switch trips, outside the travel */
    int32_t max_speed_sps, max_accel_sps2, homing_speed_sps;
    uint8_t pulse_us;              /* step pulse width */
} hp_platform_cfg_t;

/* Bytes the platform block adds to a CONFIG payload. */
#define HP_PLATFORM_CFG_LEN 26u

typedef struct {
    uint8_t n_tendons;
    hp_tendon_cfg_t tendon[HP_MAX_TENDONS];
    int32_t kp_q16, ki_q16, kd_q16;
    uint16_t output_limit_permille;
    uint16_t control_hz;
    uint16_t watchdog_ms;
    uint16_t pressure_full_scale_mbar;
    uint16_t over_pressure_mbar;
    uint16_t runaway_mbar_per_s;
    uint16_t signal_loss_ua;
    hp_platform_cfg_t platform;
} hp_config_t;

typedef enum {
    HP_CONFIG_OK = 0,
    HP_CONFIG_BAD_LENGTH, /* the payload length does not match n_tendons */
    HP_CONFIG_BAD_VALUE   /* a value is outside what the protocol allows */
} hp_config_result_t;

/* Payload length of a CONFIG for n tendons (without the platform block). */
#define HP_CONFIG_LEN(n) (27u + 16u * (unsigned)(n))

/* Length check only (done before the sequence window, see protocol.md). */
int hp_config_length_ok(const uint8_t *payload, uint8_t len);

/* Decode and validate; *out is written only on HP_CONFIG_OK. max_channels is
 * the number of motor channels the board has. */
hp_config_result_t hp_config_parse(hp_config_t *out, const uint8_t *payload,
                                   uint8_t len, uint8_t max_channels);

#endif
