#include "config.h"

#include "hp_wire.h"

int hp_config_length_ok(const uint8_t *payload, uint8_t len)
{
    return len >= 1 && HP_CONFIG_LEN(payload[0]) == len;
}

hp_config_result_t hp_config_parse(hp_config_t *out, const uint8_t *payload,
                                   uint8_t len, uint8_t max_channels)
{
    hp_config_t c;
    const uint8_t *p = payload;
    uint8_t i;

    if (!hp_config_length_ok(payload, len))
        return HP_CONFIG_BAD_LENGTH;
    c.n_tendons = *p++;
    if (c.n_tendons < 1 || c.n_tendons > HP_MAX_TENDONS || c.n_tendons > max_channels)
        return HP_CONFIG_BAD_VALUE;
    for (i = 0; i < c.n_tendons; i++) {
        hp_tendon_cfg_t *t = &c.tendon[i];
        t->min_counts = hp_get_i32(p);
        t->max_counts = hp_get_i32(p + 4);
        t->max_speed_cps = hp_get_i32(p + 8);
        t->max_accel_cps2 = hp_get_i32(p + 12);
        p += 16;
        if (t->min_counts >= t->max_counts || t->max_speed_cps <= 0 || t->max_accel_cps2 <= 0)
            return HP_CONFIG_BAD_VALUE;
    }
    for (; i < HP_MAX_TENDONS; i++) {
        c.tendon[i].min_counts = c.tendon[i].max_counts = 0;
        c.tendon[i].max_speed_cps = c.tendon[i].max_accel_cps2 = 0;
    }
    c.kp_q16 = hp_get_i32(p);
    c.ki_q16 = hp_get_i32(p + 4);
    c.kd_q16 = hp_get_i32(p + 8);
    p += 12;
    c.output_limit_permille = hp_get_u16(p);
    c.control_hz = hp_get_u16(p + 2);
    c.watchdog_ms = hp_get_u16(p + 4);
    c.pressure_full_scale_mbar = hp_get_u16(p + 6);
    c.over_pressure_mbar = hp_get_u16(p + 8);
    c.runaway_mbar_per_s = hp_get_u16(p + 10);
    c.signal_loss_ua = hp_get_u16(p + 12);

    /* Negative gains would turn the loop into positive feedback. */
    if (c.kp_q16 < 0 || c.ki_q16 < 0 || c.kd_q16 < 0)
        return HP_CONFIG_BAD_VALUE;
    if (c.output_limit_permille > 1000u)
        return HP_CONFIG_BAD_VALUE;
    if (c.control_hz < 1000u || c.control_hz > HP_CONTROL_HZ_MAX)
        return HP_CONFIG_BAD_VALUE;
    if (c.watchdog_ms == 0u || c.pressure_full_scale_mbar == 0u ||
        c.over_pressure_mbar == 0u || c.runaway_mbar_per_s == 0u)
        return HP_CONFIG_BAD_VALUE;
    /* Above 4 mA the loss check would fire at zero pressure. */
    if (c.signal_loss_ua > 4000u)
        return HP_CONFIG_BAD_VALUE;
    *out = c;
    return HP_CONFIG_OK;
}
