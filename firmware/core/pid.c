#include "pid.h"

/* Bounds that keep every int64 product and sum below 2^63 whatever the
 * encoders report; anything near them saturates the output anyway. */
#define ERR_MAX (1l << 24)
#define INTEGRAL_MAX (1l << 30)
#define TERM_MAX ((int64_t)1 << 60)

static int64_t clamp64(int64_t x, int64_t lim)
{
    return x > lim ? lim : (x < -lim ? -lim : x);
}

/* floor((x + 2^15) / 2^16): round a Q16.16 value to the nearest integer
 * without shifting a negative number (implementation-defined in C99). */
static int64_t q16_round(int64_t x)
{
    x += 0x8000;
    return x >= 0 ? x / 65536 : -((-x + 65535) / 65536);
}

void hp_pid_reset(hp_pid_t *pid)
{
    pid->integral = 0;
    pid->e_prev = 0;
    pid->primed = 0;
}

static int64_t output_q16(const hp_pid_gains_t *g, int32_t e, int32_t integral, int32_t de)
{
    int64_t p = (int64_t)g->kp_q16 * e;
    int64_t i = (int64_t)g->ki_q16 * integral / (int64_t)g->control_hz;
    int64_t d = clamp64((int64_t)g->kd_q16 * de, TERM_MAX >> 16) * (int64_t)g->control_hz;
    return clamp64(p, TERM_MAX) + clamp64(i, TERM_MAX) + clamp64(d, TERM_MAX);
}

int16_t hp_pid_step(hp_pid_t *pid, const hp_pid_gains_t *g, int32_t error)
{
    int32_t e = (int32_t)clamp64(error, ERR_MAX);
    int32_t de = pid->primed ? e - pid->e_prev : 0;
    int32_t s = (int32_t)clamp64((int64_t)pid->integral + e, INTEGRAL_MAX);
    int64_t lim = g->limit_permille;
    int64_t u = q16_round(output_q16(g, e, s, de));

    if ((u > lim && e > 0) || (u < -lim && e < 0)) {
        s = pid->integral; /* saturated and pushing further: do not integrate */
        u = q16_round(output_q16(g, e, s, de));
    }
    pid->integral = s;
    pid->e_prev = e;
    pid->primed = 1;
    return (int16_t)clamp64(u, lim);
}
