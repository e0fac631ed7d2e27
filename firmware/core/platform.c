#include "platform.h"

uint32_t hp_isqrt32(uint32_t x)
{
    uint32_t r = 0, bit = 1ul << 30;
    while (bit > x)
        bit >>= 2;
    while (bit) {
        if (x >= r + bit) {
            x -= r + bit;
            r = (r >> 1) + bit;
        } else {
            r >>= 1;
        }
        bit >>= 2;
    }
    return r;
}

void hp_platform_reset(hp_platform_t *p)
{
    p->pos = 0;
    p->frac = 500;
    p->v = 0;
    p->homed = 0;
    p->phase = HP_HOME_NONE;
    p->sw = 0;
    p->seek_moved = 0;
}

void hp_platform_limits(hp_platform_t *p, int32_t vmax, int32_t amax)
{
    uint32_t a2 = 2u * (uint32_t)amax;
    p->dv = amax / 1000;
    p->a2k = a2 / 1000u;
    p->a2r = a2 % 1000u;
    /* 2 a |e| >= (2 vmax)^2  <=>  |e| >= 2 vmax^2 / a */
    p->far = (uint32_t)(2u * (uint32_t)vmax * (uint32_t)vmax / (uint32_t)amax);
    {
        uint8_t k;
        for (k = 0; k < 16u; k++) {
            uint32_t r = hp_isqrt32(a2 * k); /* a2 <= 2e7: a2 * 15 < 2^32 */
            p->brake[k] = (uint16_t)(r > 0xFFFFu ? 0xFFFFu : r);
        }
    }
}

/* Move by v milli-steps (one millisecond at v steps/s); the whole steps.
 * |v| <= HP_PLATFORM_SPS_MAX: a few subtractions, no division. */
static int32_t integrate(hp_platform_t *p, int32_t v)
{
    int32_t n = 0;
    p->v = v;
    p->frac += v;
    while (p->frac >= 1000) {
        p->frac -= 1000;
        n++;
    }
    while (p->frac < 0) {
        p->frac += 1000;
        n--;
    }
    p->pos += n;
    return n;
}

static int32_t limit_change(const hp_platform_t *p, int32_t v_goal)
{
    if (v_goal > p->v + p->dv)
        return p->v + p->dv;
    if (v_goal < p->v - p->dv)
        return p->v - p->dv;
    return v_goal;
}

int32_t hp_platform_follow(hp_platform_t *p, int32_t target, int32_t v_target, int32_t vmax)
{
    int32_t d = target - p->pos; /* |d| < 2^22: CONFIG keeps the travel below 2^21 */
    int32_t e, corr, v;
    uint32_t mag, steps;
    if (d == 0 && v_target == 0 && p->v == 0)
        return integrate(p, 0); /* standing in the target's step: nothing to do */
    if (d > 0x1FFFFF)
        d = 0x1FFFFF;
    if (d < -0x1FFFFF)
        d = -0x1FFFFF;
    /* the error in milli-steps from the middle of the target's step */
    e = d * 1000 + 500 - p->frac;
    mag = (uint32_t)(e < 0 ? -e : e);
    /* the braking speed sqrt(2 a |d|) on the whole steps of the error (the AVR has no
     * time for a division a step), where it can matter: below 2 vmax */
    steps = (uint32_t)(d < 0 ? -d : d);
    if (steps >= p->far)
        corr = 2 * vmax;
    else if (steps < 16u)
        corr = p->brake[steps];
    else
        corr = (int32_t)hp_isqrt32((p->a2k * 1000u + p->a2r) * steps);
    if ((uint32_t)corr > mag) /* at most the error, closed within this millisecond */
        corr = (int32_t)mag;
    v = v_target + (e < 0 ? -corr : corr);
    if (v > vmax)
        v = vmax;
    if (v < -vmax)
        v = -vmax;
    return integrate(p, limit_change(p, v));
}

int32_t hp_platform_run_at(hp_platform_t *p, int32_t v_goal)
{
    return integrate(p, limit_change(p, v_goal));
}
