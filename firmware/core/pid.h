/* One PID position loop in fixed point (the ATmega2560 has no FPU).
 *
 * u[k] = kp e[k] + (ki / f) S[k] + kd f (e[k] - e[k-1]),  S[k] = S[k-1] + e[k]
 *
 * with e in counts, f = control_hz, gains in Q16.16 per mille per count
 * (per count*s, per count/s), u rounded to the nearest per mille and clamped
 * to +-limit. Anti-windup by conditional integration: S is not updated on a
 * step where the output would saturate in the direction of the error.
 * The loop keeps (ki / f) S itself, adding (ki / f) e[k] each step rounded
 * to 2^-16 per mille: the same for constant gains, and no S to overflow. */
#ifndef HP_PID_H
#define HP_PID_H

#include <stdint.h>

/* Gains as the step uses them: the per-step factors are worked out once
 * (hp_pid_gains) and are 32-bit, so that the 1 kHz step has no division and
 * only 32 x 32 -> 64-bit products (the AVR has no 64-bit multiplier either). */
typedef struct {
    int32_t kp_q16;
    int32_t ki_step_q24; /* ki / f in Q8.24: 2^-24 per mille per count*step */
    int32_t kd_f_q16;    /* kd f in Q16.16 per mille per count/step, saturated at
                            2^15 (that gain saturates the output at 1 count/step) */
    int16_t limit_permille;
} hp_pid_gains_t;

typedef struct {
    int64_t i_q16;  /* the integral term itself, (ki / f) S in Q16.16 per mille */
    int32_t e_prev;
    uint8_t primed; /* e_prev valid: no derivative kick on the first step */
} hp_pid_t;

/* Gains >= 0, control_hz >= 1, limit 0 .. 1000 (CONFIG checks them). */
void hp_pid_gains(hp_pid_gains_t *g, int32_t kp_q16, int32_t ki_q16, int32_t kd_q16,
                  uint16_t control_hz, uint16_t limit_permille);
void hp_pid_reset(hp_pid_t *pid);
int16_t hp_pid_step(hp_pid_t *pid, const hp_pid_gains_t *g, int32_t error);

#endif
