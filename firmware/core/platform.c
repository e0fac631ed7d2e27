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
    int64_t d = (int64_t)target - p->pos;
    int32_t e, corr, v;
    uint32_t mag, q, r;
    /* the error in milli-steps from the middle of the target's step; a
     * distance over 2^21 steps is clamped (CONFIG keeps the travel below) */
    if (d > 0x1FFFFF)
        d = 0x1FFFFF;
    if (d < -0x1FFFFF)
        d = -0x1FFFFF;
    e = (int32_t)d * 1000 + 500 - p->frac;
    mag = (uint32_t)(e < 0 ? -e : e);
    q = mag / 1000u; /* |e| = q + r / 1000 steps */
    r = mag - q * 1000u;
    if (q >= p->far) {
        corr = 2 * vmax;
    } else { /* 2 a |e| = 2 a q + (2 a / 1000) r + (2 a % 1000) r / 1000 */
        uint32_t x = (p->a2k * 1000u + p->a2r) * q + p->a2k * r + p->a2r * r / 1000u;
        corr = (int32_t)hp_isqrt32(x);
    }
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
