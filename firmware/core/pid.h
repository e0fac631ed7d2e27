/* One PID position loop in fixed point (the ATmega2560 has no FPU).
 *
 * u[k] = kp e[k] + (ki / f) S[k] + kd f (e[k] - e[k-1]),  S[k] = S[k-1] + e[k]
 *
 * with e in counts, f = control_hz, gains in Q16.16 per mille per count
 * (per count*s, per count/s), u rounded to the nearest per mille and clamped
 * to +-limit. Anti-windup by conditional integration: S is not updated on a
 * step where the output would saturate in the direction of the error. */
#ifndef HP_PID_H
#define HP_PID_H

#include <stdint.h>

typedef struct {
    int32_t kp_q16, ki_q16, kd_q16;
    uint16_t control_hz;
    uint16_t limit_permille;
} hp_pid_gains_t;

typedef struct {
    int32_t integral; /* S, counts * steps, saturating */
    int32_t e_prev;
    uint8_t primed;   /* e_prev valid: no derivative kick on the first step */
} hp_pid_t;

void hp_pid_reset(hp_pid_t *pid);
int16_t hp_pid_step(hp_pid_t *pid, const hp_pid_gains_t *g, int32_t error);

#endif
