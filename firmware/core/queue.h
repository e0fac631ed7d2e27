/* The set-point queue: a fixed ring of time-stamped set-points and the
 * linear interpolation between two of them. No policy here (ordering, limits
 * and application are the core's); only storage and arithmetic. */
#ifndef HP_QUEUE_H
#define HP_QUEUE_H

#include <stdint.h>

#include "hp_limits.h"

typedef struct {
    uint32_t index;
    uint32_t t_ms;
    int32_t counts[HP_MAX_TENDONS];
    int32_t platform; /* platform target, steps (0 without the axis) */
    uint16_t pump_permille;
    uint8_t flags;
} hp_setpoint_t;

typedef struct {
    hp_setpoint_t item[HP_QUEUE_CAPACITY];
    uint8_t head; /* oldest */
    uint8_t count;
} hp_queue_t;

void hp_queue_clear(hp_queue_t *q);
uint8_t hp_queue_count(const hp_queue_t *q);
int hp_queue_full(const hp_queue_t *q);
/* Copy sp in at the tail; returns 0 (and changes nothing) when full. */
int hp_queue_push(hp_queue_t *q, const hp_setpoint_t *sp);
/* Oldest / newest, or NULL when empty. */
const hp_setpoint_t *hp_queue_front(const hp_queue_t *q);
const hp_setpoint_t *hp_queue_back(const hp_queue_t *q);
/* The k-th queued set-point (0 = front), or 0 when fewer are queued. */
const hp_setpoint_t *hp_queue_at(const hp_queue_t *q, uint8_t k);
void hp_queue_pop(hp_queue_t *q);

/* a + (b - a) (t - ta) / (tb - ta) for ta <= t <= tb, ta < tb, the step
 * from a rounded to the nearest count (halves away from zero). Exact
 * integer arithmetic, no float. */
int32_t hp_lerp_counts(int32_t a, int32_t b, uint32_t ta, uint32_t tb, uint32_t t);
/* The same in 64-bit arithmetic throughout (the slow path, exposed for tests). */
int32_t hp_lerp_counts_wide(int32_t a, int32_t b, uint32_t ta, uint32_t tb, uint32_t t);

#endif
