/* Line pressure from the 4-20 mA transducer and the three pressure stops
 * (docs/protocol.md, faults OVER_PRESSURE, PRESSURE_RUNAWAY, PRESSURE_SIGNAL).
 *
 * The runaway rate is measured over a fixed window: a sample is kept every
 * HP_PRESSURE_SAMPLE_MS and the rise is the newest sample minus the one
 * HP_PRESSURE_WINDOW_MS before it, so rate = rise * 1000 / WINDOW mbar/s.
 * A 100 ms window averages the pump's stroke ripple but still stops a
 * blocked line within a fraction of a second. */
#ifndef HP_PRESSURE_H
#define HP_PRESSURE_H

#include <stdint.h>

#define HP_PRESSURE_SAMPLE_MS 10u
#define HP_PRESSURE_WINDOW_MS 100u
#define HP_PRESSURE_SLOTS (HP_PRESSURE_WINDOW_MS / HP_PRESSURE_SAMPLE_MS + 1u)

typedef struct {
    uint16_t ring[HP_PRESSURE_SLOTS];
    uint8_t head;   /* next slot to write */
    uint8_t filled; /* samples held, up to HP_PRESSURE_SLOTS */
    uint32_t last_sample_ms;
    uint16_t loop_ua;
    uint16_t mbar;
    int32_t rate_mbar_per_s; /* over the window; 0 until the window is full */
} hp_pressure_t;

/* 4 mA -> 0, 20 mA -> full scale; below 4 mA reads 0, saturates at 65535. */
uint16_t hp_pressure_mbar(uint16_t loop_ua, uint16_t full_scale_mbar);

void hp_pressure_reset(hp_pressure_t *p);
/* A fresh reading of the present value only (the rate keeps its window). */
void hp_pressure_read(hp_pressure_t *p, uint16_t loop_ua, uint16_t full_scale_mbar);
/* Take a reading at now_ms (call every control step). */
void hp_pressure_update(hp_pressure_t *p, uint32_t now_ms, uint16_t loop_ua,
                        uint16_t full_scale_mbar);

/* Which of the three fault bits the present reading asks for. */
uint32_t hp_pressure_faults(const hp_pressure_t *p, uint16_t over_mbar,
                            uint16_t runaway_mbar_per_s, uint16_t signal_loss_ua);

#endif
