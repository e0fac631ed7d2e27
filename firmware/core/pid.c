#include "pid.h"

#define TERM_MAX (1l << 29) /* 8192 per mille in Q16 */
#define ERR_MAX (1l << 24)
#define DE_MAX (1l << 24)

static int32_t sat64(int64_t x, int32_t lim)
{
    return x > lim ? lim : (x < -lim ? -lim : (int32_t)x);
}

static int32_t sat32(int32_t x, int32_t lim)
{
    return x > lim ? lim : (x < -lim ? -lim : x);
}

/* floor(x / 2^16 + 1/2) for |x| < 2^31 - 2^15, without shifting a negative
 * number (implementation-defined in C99). */
static int32_t round_q16(int32_t x)
{
    x += 0x8000;
    if (x >= 0)
        return (int32_t)((uint32_t)x >> 16);
    return -(int32_t)(((uint32_t)(-x) + 0xFFFFu) >> 16);
}

static uint32_t in_max(int32_t k)
{
    uint32_t m = k < 0 ? -(uint32_t)k : (uint32_t)k;
    return m ? (uint32_t)TERM_MAX / m : (uint32_t)INT32_MAX;
}

/* sat(k x, TERM_MAX) exactly, in 32 bits: |k x| <= TERM_MAX when |x| <= xmax
 * = floor(TERM_MAX / |k|), and |k x| >= |k| (xmax + 1) > TERM_MAX otherwise. */
static int32_t term(int32_t k, uint32_t xmax, int32_t x)
{
    uint32_t ax = x < 0 ? -(uint32_t)x : (uint32_t)x;
    if (ax <= xmax)
        return k * x;
    return ((k < 0) != (x < 0)) ? -TERM_MAX : TERM_MAX;
}

void hp_pid_gains(hp_pid_gains_t *g, int32_t kp_q16, int32_t ki_q16, int32_t kd_q16,
                  uint16_t control_hz, uint16_t limit_permille)
{
    g->kp_q16 = kp_q16;
    g->ki_step_q16 = ki_q16 / (int32_t)control_hz;
    g->kd_f_q16 = sat64((int64_t)kd_q16 * control_hz, INT32_MAX);
    g->limit_permille = (int16_t)limit_permille;
    g->kp_in_max = in_max(g->kp_q16);
    g->ki_in_max = in_max(g->ki_step_q16);
    g->kd_in_max = in_max(g->kd_f_q16);
}

void hp_pid_reset(hp_pid_t *pid)
{
    pid->i_q16 = 0;
    pid->e_prev = 0;
    pid->primed = 0;
}

int16_t hp_pid_step(hp_pid_t *pid, const hp_pid_gains_t *g, int32_t error)
{
    int32_t e = sat32(error, ERR_MAX);
    int32_t de = pid->primed ? sat32(e - pid->e_prev, DE_MAX) : 0; /* |e| < 2^24 */
    int32_t p = term(g->kp_q16, g->kp_in_max, e);
    int32_t d = term(g->kd_f_q16, g->kd_in_max, de);
    int32_t di = term(g->ki_step_q16, g->ki_in_max, e);
    int32_t i = sat32(pid->i_q16 + di, TERM_MAX); /* |sum| < 2^30: no overflow */
    int32_t lim = g->limit_permille;
    int32_t u = round_q16(p + i + d);             /* |p + i + d| < 3 2^29 */

    if ((u > lim && e > 0) || (u < -lim && e < 0)) {
        i = pid->i_q16; /* saturated and pushing further: do not integrate */
        u = round_q16(p + i + d);
    }
    pid->i_q16 = i;
    pid->e_prev = e;
    pid->primed = 1;
    return (int16_t)sat32(u, lim);
}
