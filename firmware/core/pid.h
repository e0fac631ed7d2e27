/* One PID position loop in fixed point (the ATmega2560 has no FPU).
 *
 * u[k] = kp e[k] + I[k] + kd f (e[k] - e[k-1]),  I[k] = I[k-1] + (ki / f) e[k]
 *
 * with e in counts, f = control_hz, gains in Q16.16 per mille per count
 * (per count*s, per count/s), u rounded to the nearest per mille (halves up)
 * and clamped to +-limit. Anti-windup by conditional integration: I is not
 * updated on a step where the output would saturate in the direction of the
 * error.
 *
 * Each term is saturated at +-8192 per mille (2^29 in Q16), eight times the
 * largest output, before the sum; ki / f is kept in Q16 (2^-16 per mille per
 * count*step). The step does 32-bit arithmetic only (a 64-bit product costs
 * the AVR hundreds of cycles): hp_pid_gains precomputes, per gain, the
 * largest |input| whose product stays within 2^29; a larger input saturates
 * the term without multiplying. The result is the exact saturated product. */
#ifndef HP_PID_H
#define HP_PID_H

#include <stdint.h>

typedef struct {
    int32_t kp_q16;      /* per mille per count */
    int32_t ki_step_q16; /* ki / f: per mille per count*step */
    int32_t kd_f_q16;    /* kd f: per mille per count/step (saturated at 2^31) */
    int16_t limit_permille;
    /* floor(2^29 / gain) (2^31 - 1 for a zero gain): the largest |e| or
     * |de| whose term is not saturated */
    uint32_t kp_in_max, ki_in_max, kd_in_max;
} hp_pid_gains_t;

typedef struct {
    int32_t i_q16;  /* the integral term I in Q16.16 per mille */
    int32_t e_prev;
    uint8_t primed; /* e_prev valid: no derivative kick on the first step */
} hp_pid_t;

/* Gains >= 0, control_hz >= 1, limit 0 .. 1000 (CONFIG checks them). */
void hp_pid_gains(hp_pid_gains_t *g, int32_t kp_q16, int32_t ki_q16, int32_t kd_q16,
                  uint16_t control_hz, uint16_t limit_permille);
void hp_pid_reset(hp_pid_t *pid);
int16_t hp_pid_step(hp_pid_t *pid, const hp_pid_gains_t *g, int32_t error);

#endif
