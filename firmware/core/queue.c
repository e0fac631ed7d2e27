#include "queue.h"

void hp_queue_clear(hp_queue_t *q)
{
    q->head = 0;
    q->count = 0;
}

uint8_t hp_queue_count(const hp_queue_t *q)
{
    return q->count;
}

int hp_queue_full(const hp_queue_t *q)
{
    return q->count >= HP_QUEUE_CAPACITY;
}

int hp_queue_push(hp_queue_t *q, const hp_setpoint_t *sp)
{
    if (hp_queue_full(q))
        return 0;
    q->item[(q->head + q->count) % HP_QUEUE_CAPACITY] = *sp;
    q->count++;
    return 1;
}

const hp_setpoint_t *hp_queue_front(const hp_queue_t *q)
{
    return q->count ? &q->item[q->head] : 0;
}

const hp_setpoint_t *hp_queue_back(const hp_queue_t *q)
{
    return q->count ? &q->item[(q->head + q->count - 1u) % HP_QUEUE_CAPACITY] : 0;
}

const hp_setpoint_t *hp_queue_at(const hp_queue_t *q, uint8_t k)
{
    return k < q->count ? &q->item[(q->head + k) % HP_QUEUE_CAPACITY] : 0;
}

void hp_queue_pop(hp_queue_t *q)
{
    if (!q->count)
        return;
    q->head = (uint8_t)((q->head + 1u) % HP_QUEUE_CAPACITY);
    q->count--;
}

int32_t hp_lerp_counts(int32_t a, int32_t b, uint32_t ta, uint32_t tb, uint32_t t)
{
    /* The usual segment (a few hundred counts over tens of ms) fits 32 bits;
     * a 64-bit division would cost the AVR several thousand cycles per tendon
     * per control step. Both paths give the same result. */
    int64_t diff = (int64_t)b - (int64_t)a;
    if (tb > ta && t >= ta && t <= tb && tb - ta < 0x10000ul && diff > -0x8000 && diff < 0x8000) {
        uint32_t span32 = tb - ta;
        uint32_t m = (uint32_t)(diff < 0 ? -diff : diff) * (t - ta); /* < 2^31 */
        uint32_t q = (m + span32 / 2u) / span32;
        return diff < 0 ? a - (int32_t)q : a + (int32_t)q;
    }
    return hp_lerp_counts_wide(a, b, ta, tb, t);
}

int32_t hp_lerp_counts_wide(int32_t a, int32_t b, uint32_t ta, uint32_t tb, uint32_t t)
{
    int64_t span = (int64_t)tb - (int64_t)ta;
    int64_t num = ((int64_t)b - (int64_t)a) * ((int64_t)t - (int64_t)ta);
    int64_t q;
    if (span <= 0)
        return b;
    /* round half away from zero; C99 division truncates toward zero */
    q = (num >= 0 ? num + span / 2 : num - span / 2) / span;
    return (int32_t)((int64_t)a + q);
}
