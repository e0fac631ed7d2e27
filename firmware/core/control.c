/* The control step (docs/protocol.md, "Execution on the board"): read the
 * inputs, latch faults, advance the job clock through the queue, run the
 * position loops, write the outputs. Called at control_hz. */
#include "core_internal.h"

uint8_t hpi_n(const hp_core_t *c)
{
    return c->configured ? c->cfg.n_tendons : c->hal->n_channels;
}

void hpi_outputs_off(hp_core_t *c)
{
    uint8_t i;
    for (i = 0; i < HP_MAX_TENDONS; i++)
        c->motor[i] = 0;
    c->pump_on = 0;
    c->pump_permille = 0;
    c->vibrators = 0;
    c->hal->write_motors(c->hal->ctx, c->motor, c->hal->n_channels);
    c->hal->write_pump(c->hal->ctx, 0, 0);
    c->hal->write_vibrators(c->hal->ctx, 0);
}

void hpi_end_job(hp_core_t *c)
{
    uint8_t i;
    hp_queue_clear(&c->queue);
    c->mode = HP_MODE_IDLE;
    c->have_prev = 0;
    c->job_started = 0;
    c->ramp_valid = 0;
    c->ahead_n = 0;
    c->refusing = 0;
    for (i = 0; i < HP_MAX_TENDONS; i++)
        hp_pid_reset(&c->pid[i]);
    hpi_outputs_off(c);
}

void hpi_latch_fault(hp_core_t *c, uint32_t bits)
{
    /* The index rule restarts from the last set-point this job applied, so a
     * host resuming from last_applied_index is not told "duplicate". */
    uint8_t had_prev = c->have_prev;
    uint32_t prev_index = c->prev.index;
    c->faults |= bits;
    if (c->mode != HP_MODE_IDLE || hp_queue_count(&c->queue) || c->have_prev) {
        hpi_end_job(c);
        c->have_last_index = had_prev;
        c->last_index = prev_index;
    } else {
        hpi_outputs_off(c);
    }
}

static uint32_t position_conditions(const hp_core_t *c)
{
    uint32_t f = 0;
    uint8_t i;
    if (!c->configured)
        return 0;
    for (i = 0; i < c->cfg.n_tendons; i++) {
        if (!c->enc_ok[i])
            f |= HP_FAULT_ENCODER;
        else if (c->enc[i] < c->cfg.tendon[i].min_counts ||
                 c->enc[i] > c->cfg.tendon[i].max_counts)
            f |= HP_FAULT_LIMIT;
    }
    return f;
}

static uint32_t pressure_conditions(const hp_core_t *c)
{
    if (!c->configured)
        return 0;
    return hp_pressure_faults(&c->pressure, c->cfg.over_pressure_mbar,
                              c->cfg.runaway_mbar_per_s, c->cfg.signal_loss_ua);
}

static int watchdog_expired(const hp_core_t *c, uint32_t now)
{
    return c->wd_armed && (uint32_t)(now - c->wd_last_ms) >= hpi_watchdog_ms(c);
}

uint32_t hpi_conditions(hp_core_t *c)
{
    uint32_t f;
    /* fresh encoder reads: CLEAR must not act on a reading a step old */
    c->hal->read_encoders(c->hal->ctx, c->enc, c->enc_ok, hpi_n(c));
    if (c->configured)
        hp_pressure_read(&c->pressure, c->hal->read_loop_current_ua(c->hal->ctx),
                         c->cfg.pressure_full_scale_mbar);
    f = position_conditions(c) | pressure_conditions(c);
    if (c->hal->read_estop(c->hal->ctx))
        f |= HP_FAULT_ESTOP;
    if (watchdog_expired(c, c->hal->millis(c->hal->ctx)))
        f |= HP_FAULT_WATCHDOG;
    return f;
}

/* Plan one more of the next segment's ramps (front -> the set-point after
 * it): a 32-bit division per tendon, one per step, so that the step that
 * applies a set-point has no division to do. */
static void plan_ahead(hp_core_t *c, const hp_setpoint_t *next)
{
    const hp_setpoint_t *after = hp_queue_at(&c->queue, 1);
    uint8_t i = c->ahead_n;
    if (!after || after->t_ms == next->t_ms) /* SETPOINT refuses equal times */
        return;
    if (c->ahead_to != after->index) {
        c->ahead_to = after->index;
        i = c->ahead_n = 0;
    }
    if (i < c->cfg.n_tendons) {
        hp_ramp_plan(&c->ahead[i], next->counts[i], after->counts[i], after->t_ms - next->t_ms);
        c->ahead_n = (uint8_t)(i + 1u);
    }
}

/* Targets on the segment prev -> next at job_ms: steps of the ramps in the
 * usual case (1 ms later on the same segment; up to HP_RAMP_CATCHUP_MAX ms
 * after a step that overran), a fresh start otherwise (from the ramps planned
 * ahead when they are ready). Stepping k times is the same value as a start
 * at the new tau (firmware/tests/test_queue.c), and much cheaper: a restart
 * of six ramps after an overrun would overrun again. */
static void follow_segment(hp_core_t *c, const hp_setpoint_t *next)
{
    uint8_t i, n = c->cfg.n_tendons;
    uint32_t span = next->t_ms - c->prev.t_ms;
    uint32_t tau = c->job_ms - c->prev.t_ms;
    uint32_t k = tau - c->ramp_tau;
    if (c->ramp_valid && c->ramp_to == next->index && tau >= c->ramp_tau &&
        k <= HP_RAMP_CATCHUP_MAX) {
        while (k--)
            for (i = 0; i < n; i++)
                hp_ramp_step(&c->ramp[i], span);
    } else {
        int planned = c->ahead_to == next->index && c->ahead_n == n;
        for (i = 0; i < n; i++) {
            if (planned)
                c->ramp[i] = c->ahead[i];
            else
                hp_ramp_plan(&c->ramp[i], c->prev.counts[i], next->counts[i], span);
            hp_ramp_seek(&c->ramp[i], span, tau);
        }
        c->ramp_valid = 1;
        c->ramp_to = next->index;
    }
    c->ramp_tau = tau;
    for (i = 0; i < n; i++)
        c->target[i] = hp_ramp_value(&c->ramp[i]);
    plan_ahead(c, next);
}

/* Advance the job clock by dt and apply every set-point it reaches. */
static void advance_job(hp_core_t *c, uint32_t dt)
{
    const hp_setpoint_t *next;
    uint8_t i, n = c->cfg.n_tendons;

    next = hp_queue_front(&c->queue);
    if (!c->job_started) {
        if (!next)
            return; /* nothing queued yet: hold where RUN found the tendons */
        c->job_ms = next->t_ms;
        c->job_started = 1;
    } else if (next) {
        c->job_ms += dt; /* an empty queue freezes the clock (underrun) */
    }
    while ((next = hp_queue_front(&c->queue)) != 0 && c->job_ms >= next->t_ms) {
        c->prev = *next;
        c->have_prev = 1;
        c->last_applied_index = next->index;
        if (c->hal->applied)
            c->hal->applied(c->hal->ctx, next->index);
        hp_queue_pop(&c->queue);
    }
    if (!next) {
        c->job_ms = c->prev.t_ms; /* hold the last target until more arrive */
        for (i = 0; i < n; i++)
            c->target[i] = c->prev.counts[i];
        return;
    }
    follow_segment(c, next);
}

/* target - encoder without int32 overflow (the loop clamps it anyway) */
static int32_t error_of(const hp_core_t *c, uint8_t i)
{
    int64_t e = (int64_t)c->target[i] - (int64_t)c->enc[i];
    return e > INT32_MAX ? INT32_MAX : (e < INT32_MIN ? INT32_MIN : (int32_t)e);
}

static void write_outputs(hp_core_t *c)
{
    uint8_t i, n = c->cfg.n_tendons;
    int moving = c->mode != HP_MODE_IDLE && !c->faults;

    for (i = 0; i < HP_MAX_TENDONS; i++)
        c->motor[i] =
            (moving && i < n) ? hp_pid_step(&c->pid[i], &c->gains, error_of(c, i)) : 0;
    /* The pump runs only while the job clock runs: concrete pumped into a
     * hose that holds still (HOLD, underrun) piles up at the nozzle. */
    c->pump_on = moving && c->mode == HP_MODE_RUNNING && c->have_prev &&
                 hp_queue_count(&c->queue) && (c->prev.flags & HP_FLAG_PUMP);
    c->pump_permille = c->pump_on ? c->prev.pump_permille : 0;
    c->vibrators = (moving && c->have_prev) ? (uint8_t)((c->prev.flags >> 1) & 3u) : 0;
    c->hal->write_motors(c->hal->ctx, c->motor, c->hal->n_channels);
    c->hal->write_pump(c->hal->ctx, c->pump_on, c->pump_permille);
    c->hal->write_vibrators(c->hal->ctx, c->vibrators);
}

void hp_core_control_step(hp_core_t *c)
{
    const hp_hal_t *h = c->hal;
    uint32_t now = h->millis(h->ctx);
    uint32_t dt = c->stepped ? (uint32_t)(now - c->last_step_ms) : 0;
    uint32_t faults = 0;

    c->last_step_ms = now;
    c->stepped = 1;
    h->read_encoders(h->ctx, c->enc, c->enc_ok, hpi_n(c));
    c->estop_in = h->read_estop(h->ctx) ? 1 : 0;
    if (c->configured)
        hp_pressure_update(&c->pressure, now, h->read_loop_current_ua(h->ctx),
                           c->cfg.pressure_full_scale_mbar);

    if (c->estop_in)
        faults |= HP_FAULT_ESTOP;
    faults |= position_conditions(c) | pressure_conditions(c);
    if (watchdog_expired(c, now))
        faults |= HP_FAULT_WATCHDOG;
    if (faults)
        hpi_latch_fault(c, faults);

    if (!c->configured) {
        hpi_outputs_off(c); /* nothing may move without limits */
        return;
    }
    if (c->mode == HP_MODE_RUNNING && !c->faults)
        advance_job(c, dt);
    write_outputs(c);
}
