/* The platform axis' step generator: a stepper position that follows a
 * moving target within a speed and an acceleration limit, one millisecond at
 * a time, in whole steps per millisecond for the board's step timer. Integer
 * arithmetic only (docs/protocol.md, "The platform axis"). */
#ifndef HP_PLATFORM_H
#define HP_PLATFORM_H

#include <stdint.h>

typedef enum {
    HP_HOME_NONE = 0, /* not homing */
    HP_HOME_SEEK = 1, /* towards the switch at the homing speed */
    HP_HOME_BACK = 2  /* tripped: position set, back to the travel's end */
} hp_home_phase_t;

typedef struct {
    int32_t pos;  /* steps emitted: the axis' position once homed */
    int32_t frac; /* the position's part below a step, 0 .. 999 milli-steps */
    int32_t v;    /* steps/s over the last millisecond (= milli-steps per ms) */
    uint8_t homed;
    uint8_t phase;      /* hp_home_phase_t */
    uint8_t sw;         /* the limit switch input at the last control step */
    int32_t seek_moved; /* steps moved while seeking the switch */
    /* from hp_platform_limits: the acceleration's step per ms, 2 a, and the
     * error (steps) beyond which the braking speed sqrt(2 a |e|) exceeds
     * 2 vmax (so 2 a |e| stays below 2^32) */
    int32_t dv;
    uint32_t a2, far;
    uint16_t brake[16]; /* sqrt(2 a k) for k = 0 .. 15 steps: no root while tracking */
} hp_platform_t;

/* floor(sqrt(x)) */
uint32_t hp_isqrt32(uint32_t x);

/* Stop (at once) and forget where the axis is: position 0, unhomed. */
void hp_platform_reset(hp_platform_t *p);
/* The limits of the configuration (vmax <= HP_PLATFORM_SPS_MAX, amax >= 1000
 * steps/s^2), once per CONFIG: no division per step for them. */
void hp_platform_limits(hp_platform_t *p, int32_t vmax, int32_t amax);

/* One millisecond towards target (steps) moving at v_target (steps/s): the
 * speed commanded is v_target plus a correction that closes the error no
 * faster than a stop within max_accel allows (sqrt(2 a |e|), |e| in whole
 * steps, at most the error itself in a millisecond), then limited to
 * +-vmax and to a change of floor(amax / 1000) steps/s from the last millisecond.
 * Returns the steps to emit over this millisecond (the position moves by as
 * many). The target is the middle of its step. */
int32_t hp_platform_follow(hp_platform_t *p, int32_t target, int32_t v_target, int32_t vmax);

/* One millisecond at the speed v_goal (steps/s), approached within amax. */
int32_t hp_platform_run_at(hp_platform_t *p, int32_t v_goal);

#endif
