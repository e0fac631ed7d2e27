#include "pid.h"

/* Bounds that keep every int64 product and sum below 2^63 whatever the
 * encoders report; anything near them saturates the output anyway. */
#define ERR_MAX (1l << 24)
#define DE_MAX (1l << 15)
#define TERM_MAX ((int64_t)1 << 56)
#define I_MAX ((int64_t)1 << 40) /* 2^24 per mille: far beyond any output */

static int64_t clamp64(int64_t x, int64_t lim)
{
    return x > lim ? lim : (x < -lim ? -lim : x);
}

/* floor(x / 2^16 + 1/2): to the nearest, halves up. Shifts of the unsigned
 * magnitude: a signed 64-bit division would cost the AVR thousands of
 * cycles, and shifting a negative number is implementation-defined. */
static int64_t round_q16(int64_t x)
{
    x += 0x8000;
    if (x >= 0)
        return (int64_t)((uint64_t)x >> 16);
    return -(int64_t)(((uint64_t)(-x) + 0xFFFFu) >> 16);
}

/* Q24 -> Q16, to the nearest (halves up), by unsigned shifts as above. */
static int64_t round_q24_to_q16(int64_t x)
{
    x += 0x80;
    if (x >= 0)
        return (int64_t)((uint64_t)x >> 8);
    return -(int64_t)(((uint64_t)(-x) + 0xFFu) >> 8);
}

void hp_pid_gains(hp_pid_gains_t *g, int32_t kp_q16, int32_t ki_q16, int32_t kd_q16,
                  uint16_t control_hz, uint16_t limit_permille)
{
    g->kp_q16 = kp_q16;
    /* ki_q16 < 2^31 and control_hz >= 256 keep this below 2^31 */
    g->ki_step_q24 = (int32_t)clamp64(((int64_t)ki_q16 * 256) / (int64_t)control_hz, INT32_MAX);
    g->kd_f_q16 = (int32_t)clamp64((int64_t)kd_q16 * control_hz, INT32_MAX);
    g->limit_permille = (int16_t)limit_permille;
}

void hp_pid_reset(hp_pid_t *pid)
{
    pid->i_q16 = 0;
    pid->e_prev = 0;
    pid->primed = 0;
}

int16_t hp_pid_step(hp_pid_t *pid, const hp_pid_gains_t *g, int32_t error)
{
    int32_t e = (int32_t)clamp64(error, ERR_MAX);
    /* a change of 2^15 counts in one step is no motion, it is a fault */
    int32_t de = pid->primed ? (int32_t)clamp64((int64_t)e - pid->e_prev, DE_MAX) : 0;
    int64_t p = (int64_t)g->kp_q16 * e;                                   /* < 2^55 */
    int64_t d = (int64_t)g->kd_f_q16 * de;                               /* < 2^46 */
    int64_t di = round_q24_to_q16((int64_t)g->ki_step_q24 * e);          /* < 2^55 */
    int64_t i = clamp64(pid->i_q16 + di, I_MAX);
    int64_t lim = g->limit_permille;
    int64_t u = round_q16(p + i + d);

    if ((u > lim && e > 0) || (u < -lim && e < 0)) {
        i = pid->i_q16; /* saturated and pushing further: do not integrate */
        u = round_q16(p + i + d);
    }
    pid->i_q16 = i;
    pid->e_prev = e;
    pid->primed = 1;
    return (int16_t)clamp64(u, lim);
}
