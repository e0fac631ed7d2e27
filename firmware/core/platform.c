#include "platform.h"

#include "hp_limits.h"

#if HP_PLATFORM_SPS_MAX > 16000
#error "the generator squares speeds below 2 HP_PLATFORM_SPS_MAX in 16 bits"
#endif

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
    p->a2 = a2;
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
 * |v| <= HP_PLATFORM_SPS_MAX and 0 <= frac < 1000: the sum fits 16 bits, a
 * few 16-bit subtractions (one a step), no division. */
static int32_t integrate(hp_platform_t *p, int32_t v)
{
    int16_t n = 0, f = (int16_t)((int16_t)p->frac + (int16_t)v);
    p->v = v;
    while (f >= 1000) {
        f -= 1000;
        n++;
    }
    while (f < 0) {
        f += 1000;
        n--;
    }
    p->frac = f;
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

/* clamp(vt + min(floor(sqrt(x)), mag), lo, hi) for lo < hi, x < (2 vmax)^2
 * and hi - lo <= 2 vmax: the root only as far as the window [lo, hi] needs it
 * (squares of 16-bit numbers, a binary search over the window: at most
 * log2(2 dv + 1) of them, 6 at 32 000 steps/s^2), not the 16 rounds of a
 * 32-bit root that no clamp would keep. */
static int32_t toward(int32_t vt, uint32_t x, uint32_t mag, int32_t lo, int32_t hi)
{
    int32_t ch = hi - vt, cl = lo - vt;
    uint32_t rl, rh;
    if (ch <= 0)
        return hi; /* vt + c >= vt >= hi */
    if ((uint32_t)ch <= 0xFFFFu && mag >= (uint32_t)ch &&
        x >= (uint32_t)(uint16_t)ch * (uint16_t)ch)
        return hi; /* c >= ch */
    if (cl >= 0xFFFF)
        return lo; /* c < 2 vmax <= 2 HP_PLATFORM_SPS_MAX < cl */
    if (cl >= 0) {
        /* c <= cl: the magnitude, or floor(sqrt(x)) <= cl, x < (cl + 1)^2 */
        if (mag <= (uint32_t)cl || x < (uint32_t)(uint16_t)(cl + 1) * (uint16_t)(cl + 1))
            return lo;
        rl = (uint32_t)cl + 1u;
    } else {
        rl = 0;
    }
    /* now cl < c < ch: c = min(r, mag), r in [rl, rh) with rl^2 <= x < rh^2 */
    rh = (uint32_t)ch <= mag ? (uint32_t)ch : mag;
    if (rh > 0xFFFFu)
        rh = 0xFFFFu; /* x < (2 vmax)^2 < 0xFFFF^2: r < rh <= mag, c = r */
    else if (rh == mag && x >= (uint32_t)(uint16_t)mag * (uint16_t)mag)
        return vt + (int32_t)mag; /* r >= mag: c = mag */
    while (rh - rl > 1u) {
        uint16_t m = (uint16_t)((rl + rh) >> 1);
        if ((uint32_t)m * m <= x)
            rl = m;
        else
            rh = m;
    }
    return vt + (int32_t)rl;
}

int32_t hp_platform_follow(hp_platform_t *p, int32_t target, int32_t v_target, int32_t vmax)
{
    int32_t d = target - p->pos; /* |d| < 2^22: CONFIG keeps the travel below 2^21 */
    int32_t lo, hi, corr;
    uint32_t mag, steps;
    int neg;
    if (d == 0 && v_target == 0 && p->v == 0)
        return integrate(p, 0); /* standing in the target's step: nothing to do */
    if (d > 0x1FFFFF)
        d = 0x1FFFFF;
    if (d < -0x1FFFFF)
        d = -0x1FFFFF;
    steps = (uint32_t)(d < 0 ? -d : d);
    /* the error in milli-steps from the middle of the target's step; only its
     * sign matters beyond 32 steps (it is then above any correction, < 2 vmax) */
    if (steps < 32u) {
        int16_t e = (int16_t)((int16_t)d * 1000 + 500 - (int16_t)p->frac);
        neg = e < 0;
        mag = (uint32_t)(uint16_t)(e < 0 ? -e : e);
    } else {
        neg = d < 0;
        mag = 0xFFFFFFFFul;
    }
    /* the speeds this millisecond can have: within vmax and one acceleration
     * step of the last (|v| <= vmax, so the window is never empty) */
    lo = p->v - p->dv;
    if (lo < -vmax)
        lo = -vmax;
    hi = p->v + p->dv;
    if (hi > vmax)
        hi = vmax;
    /* the braking speed sqrt(2 a |d|) on the whole steps of the error (the AVR has
     * no time for a division a step), where it can matter: below 2 vmax */
    if (steps >= p->far || steps < 16u) {
        corr = steps >= p->far ? 2 * vmax : (int32_t)p->brake[steps];
        if ((uint32_t)corr > mag) /* at most the error, closed within this millisecond */
            corr = (int32_t)mag;
        corr = v_target + (neg ? -corr : corr);
        return integrate(p, corr < lo ? lo : (corr > hi ? hi : corr));
    }
    {
        uint32_t x = p->a2 * steps; /* 2 a steps < (2 vmax)^2 */
        if (neg) /* mirrored: -v = clamp(-vt + c, -hi, -lo) */
            return integrate(p, -toward(-v_target, x, mag, -hi, -lo));
        return integrate(p, toward(v_target, x, mag, lo, hi));
    }
}

int32_t hp_platform_run_at(hp_platform_t *p, int32_t v_goal)
{
    return integrate(p, limit_change(p, v_goal));
}
