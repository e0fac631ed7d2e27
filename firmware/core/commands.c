/* Host commands (docs/protocol.md, "Commands"): what each one does to the
 * board and what it answers. Every command gets exactly one answer. */
#include "core_internal.h"
#include "crc.h"
#include "hp_wire.h"

#define SETPOINT_LEN(n) (11u + 4u * (unsigned)(n))

int hpi_check_frame(const hp_core_t *c, const hp_frame_t *f)
{
    switch (f->cmd) {
    case HP_CMD_HELLO:
        return f->len == 1 ? 0 : -2;
    case HP_CMD_CONFIG:
        return hp_config_length_ok(f->payload, f->len) ? 0 : -2;
    case HP_CMD_SETPOINT:
        if (c->configured)
            return f->len == SETPOINT_LEN(c->cfg.n_tendons) + (hpi_has_platform(c) ? 4u : 0u)
                       ? 0
                       : -2;
        /* without a configuration any well-formed length waits for the
         * NOT_CONFIGURED answer */
        return (f->len >= SETPOINT_LEN(1) && f->len <= SETPOINT_LEN(HP_MAX_TENDONS) &&
                (f->len - 11u) % 4u == 0)
                   ? 0
                   : -2;
    case HP_CMD_RUN:
    case HP_CMD_HOLD:
    case HP_CMD_ABORT:
    case HP_CMD_CLEAR:
    case HP_CMD_ESTOP:
    case HP_CMD_HEARTBEAT:
    case HP_CMD_STATUS:
    case HP_CMD_STATS:
    case HP_CMD_HOME:
        return f->len == 0 ? 0 : -2;
    default:
        return -1;
    }
}

static void bad_payload(hp_core_t *c, uint8_t seq)
{
    c->bad_payloads++;
    hpi_nak(c, seq, HP_NAK_BAD_PAYLOAD);
}

/* Every reply payload starts with the SEQ of the command it answers (the
 * header SEQ is the board's own counter), as ACK and NAK do. */
static void reply_hello(hp_core_t *c, uint8_t seq)
{
    uint8_t p[12], *w = p;
    w = hp_put_u8(w, seq);
    w = hp_put_u8(w, HP_PROTOCOL_VERSION);
    w = hp_put_u8(w, HP_FW_MAJOR);
    w = hp_put_u8(w, HP_FW_MINOR);
    w = hp_put_u8(w, HP_FW_PATCH);
    w = hp_put_u8(w, hpi_n(c));
    w = hp_put_u16(w, HP_QUEUE_CAPACITY);
    w = hp_put_u32(w, c->configured ? c->config_crc : 0u);
    hpi_send(c, HP_REPLY_HELLO, p, (uint8_t)(w - p));
}

static void reply_status(hp_core_t *c, uint8_t seq)
{
    uint8_t p[23 + 6 * HP_MAX_TENDONS + 5], *w = p;
    uint8_t i, n = hpi_n(c);
    w = hp_put_u8(w, seq);
    w = hp_put_u32(w, c->hal->millis(c->hal->ctx));
    w = hp_put_u32(w, c->job_ms);
    w = hp_put_u8(w, hp_core_state(c));
    w = hp_put_u32(w, c->faults);
    w = hp_put_u32(w, c->last_applied_index);
    w = hp_put_u16(w, hp_queue_count(&c->queue));
    w = hp_put_u16(w, c->pressure.mbar);
    w = hp_put_u8(w, n);
    for (i = 0; i < n; i++)
        w = hp_put_i32(w, c->enc[i]);
    for (i = 0; i < n; i++)
        w = hp_put_u16(w, (uint16_t)c->motor[i]);
    if (hpi_has_platform(c)) {
        w = hp_put_i32(w, c->plat.pos);
        w = hp_put_u8(w, hp_core_platform_flags(c));
    }
    hpi_send(c, HP_REPLY_STATUS, p, (uint8_t)(w - p));
}

static void reply_stats(hp_core_t *c, uint8_t seq)
{
    uint8_t p[29], *w = p;
    w = hp_put_u8(w, seq);
    w = hp_put_u32(w, c->parser.frames_ok);
    w = hp_put_u32(w, c->parser.crc_errors);
    w = hp_put_u32(w, c->parser.length_errors);
    w = hp_put_u32(w, c->unknown_commands);
    w = hp_put_u32(w, c->bad_payloads);
    w = hp_put_u32(w, c->out_of_window);
    w = hp_put_u32(w, c->duplicates);
    hpi_send(c, HP_REPLY_STATS, p, (uint8_t)(w - p));
}

static void cmd_config(hp_core_t *c, const hp_frame_t *f)
{
    hp_config_t cfg;
    uint8_t i;
    /* Limits and gains change under a job only when nothing can move. */
    if (c->mode != HP_MODE_IDLE || c->faults || hp_queue_count(&c->queue)) {
        bad_payload(c, f->seq);
        return;
    }
    if (hp_config_parse(&cfg, f->payload, f->len, c->hal->n_channels) != HP_CONFIG_OK ||
        (cfg.platform.present && (!c->hal->platform_steps || !c->hal->read_platform_limit))) {
        bad_payload(c, f->seq); /* (a board without the axis' outputs refuses it) */
        return;
    }
    c->cfg = cfg;
    c->config_crc = hp_crc32(f->payload, f->len);
    c->configured = 1;
    hp_pid_gains(&c->gains, cfg.kp_q16, cfg.ki_q16, cfg.kd_q16, cfg.control_hz,
                 cfg.output_limit_permille);
    for (i = 0; i < HP_MAX_TENDONS; i++)
        hp_pid_reset(&c->pid[i]);
    hp_pressure_reset(&c->pressure);
    /* new steps per metre, travel or switch: the axis must be homed again */
    hp_platform_reset(&c->plat);
    if (cfg.platform.present)
        hp_platform_limits(&c->plat, cfg.platform.max_speed_sps, cfg.platform.max_accel_sps2);
    hpi_end_job(c);
    c->have_last_index = 0;
    hpi_ack(c, f->seq, HP_ACK_APPLIED);
}

/* Where the tendons are now, for a set-point with no set-point before it. */
static int32_t current_position(const hp_core_t *c, uint8_t i)
{
    return c->mode == HP_MODE_IDLE ? c->enc[i] : c->target[i];
}

/* The platform target's travel and speed (docs/protocol.md, "The platform
 * axis"): 0 when fine, else the PLATFORM fault is latched and LIMIT sent. */
static int platform_refused(hp_core_t *c, const hp_setpoint_t *sp, const hp_setpoint_t *ref,
                            uint8_t seq)
{
    const hp_platform_cfg_t *pf = &c->cfg.platform;
    uint64_t vmax = (uint64_t)pf->max_speed_sps;
    int bad;
    if (sp->platform < pf->min_steps || sp->platform > pf->max_steps) {
        bad = 1;
    } else if (ref) {
        int64_t dx = (int64_t)sp->platform - ref->platform;
        bad = (uint64_t)(dx < 0 ? -dx : dx) * 1000u > vmax * (uint64_t)(sp->t_ms - ref->t_ms);
    } else { /* one control period's travel from where the axis is */
        int32_t here = c->mode == HP_MODE_IDLE ? c->plat.pos : c->target[c->cfg.n_tendons];
        int64_t dx = (int64_t)sp->platform - here;
        bad = (uint64_t)(dx < 0 ? -dx : dx) * c->cfg.control_hz > vmax;
    }
    if (bad) {
        hpi_latch_fault(c, HP_FAULT_PLATFORM);
        hpi_nak(c, seq, HP_NAK_LIMIT);
    }
    return bad;
}

static uint32_t abs_diff(int32_t a, int32_t b)
{
    int64_t d = (int64_t)a - (int64_t)b;
    return (uint32_t)(d < 0 ? -d : d);
}

static void cmd_setpoint(hp_core_t *c, const hp_frame_t *f)
{
    hp_setpoint_t sp;
    const hp_setpoint_t *ref;
    const uint8_t *p = f->payload;
    uint8_t i, n;

    if (!c->configured) {
        hpi_nak(c, f->seq, HP_NAK_NOT_CONFIGURED);
        return;
    }
    n = c->cfg.n_tendons;
    sp.index = hp_get_u32(p);
    sp.t_ms = hp_get_u32(p + 4);
    for (i = 0; i < HP_MAX_TENDONS; i++)
        sp.counts[i] = i < n ? hp_get_i32(p + 8 + 4 * i) : 0;
    sp.pump_permille = hp_get_u16(p + 8 + 4 * n);
    sp.flags = p[10 + 4 * n];
    sp.platform = hpi_has_platform(c) ? hp_get_i32(p + 11 + 4 * n) : 0;

    if (c->have_last_index && sp.index <= c->last_index) {
        hpi_ack(c, f->seq, HP_ACK_DUPLICATE); /* already queued: not again */
        return;
    }
    if (c->faults) {
        hpi_nak(c, f->seq, HP_NAK_FAULTED);
        return;
    }
    /* a stepper has no absolute position: nothing moves it before homing */
    if (hpi_has_platform(c) && (!c->plat.homed || c->plat.phase != HP_HOME_NONE)) {
        hpi_nak(c, f->seq, HP_NAK_NOT_HOMED);
        return;
    }
    if (sp.pump_permille > 1000u || (sp.flags & (uint8_t)~HP_FLAGS_KNOWN)) {
        bad_payload(c, f->seq);
        return;
    }
    /* After a QUEUE_FULL only the refused set-point may come next: taking a
     * later one first would leave a hole the resend could never fill (it
     * would look like a duplicate). */
    if ((c->refusing && sp.index != c->refused_index) || hp_queue_full(&c->queue)) {
        if (!c->refusing) {
            c->refusing = 1;
            c->refused_index = sp.index;
        }
        hpi_ack(c, f->seq, HP_ACK_QUEUE_FULL);
        return;
    }
    ref = hp_queue_back(&c->queue);
    if (!ref && c->have_prev)
        ref = &c->prev;
    if (ref && sp.t_ms <= ref->t_ms) {
        bad_payload(c, f->seq);
        return;
    }
    for (i = 0; i < n; i++) {
        if (sp.counts[i] < c->cfg.tendon[i].min_counts ||
            sp.counts[i] > c->cfg.tendon[i].max_counts) {
            hpi_latch_fault(c, HP_FAULT_LIMIT);
            hpi_nak(c, f->seq, HP_NAK_LIMIT);
            return;
        }
    }
    for (i = 0; i < n; i++) {
        uint64_t vmax = (uint64_t)c->cfg.tendon[i].max_speed_cps;
        int too_fast;
        if (ref) /* |dx| / dt > vmax, with dt in ms */
            too_fast = (uint64_t)abs_diff(sp.counts[i], ref->counts[i]) * 1000u >
                       vmax * (uint64_t)(sp.t_ms - ref->t_ms);
        else /* no predecessor: at most one control period's travel away */
            too_fast = (uint64_t)abs_diff(sp.counts[i], current_position(c, i)) *
                           c->cfg.control_hz >
                       vmax;
        if (too_fast) {
            hpi_latch_fault(c, HP_FAULT_SPEED);
            hpi_nak(c, f->seq, HP_NAK_LIMIT);
            return;
        }
    }
    if (hpi_has_platform(c) && platform_refused(c, &sp, ref, f->seq))
        return;
    hp_queue_push(&c->queue, &sp);
    c->have_last_index = 1;
    c->last_index = sp.index;
    c->refusing = 0;
    hpi_ack(c, f->seq, HP_ACK_APPLIED);
}

static void cmd_run(hp_core_t *c, uint8_t seq)
{
    uint8_t i;
    if (!c->configured) {
        hpi_nak(c, seq, HP_NAK_NOT_CONFIGURED);
        return;
    }
    if (c->faults) {
        hpi_nak(c, seq, HP_NAK_FAULTED);
        return;
    }
    if (hpi_has_platform(c) && (!c->plat.homed || c->plat.phase != HP_HOME_NONE)) {
        hpi_nak(c, seq, HP_NAK_NOT_HOMED);
        return;
    }
    if (c->mode == HP_MODE_IDLE) {
        /* take over from where the tendons are, without a derivative kick */
        for (i = 0; i < HP_MAX_TENDONS; i++) {
            c->target[i] = c->enc[i];
            hp_pid_reset(&c->pid[i]);
        }
        hpi_clock_reset(c);
        c->target[c->cfg.n_tendons] = c->plat.pos;
    }
    c->mode = HP_MODE_RUNNING;
    hpi_clock_run(c); /* after a HOLD: speed up along the path */
    hpi_ack(c, seq, HP_ACK_APPLIED);
}

/* HOME: seek the limit switch (docs/protocol.md, "The platform axis"). */
static void cmd_home(hp_core_t *c, uint8_t seq)
{
    if (!c->configured || !hpi_has_platform(c)) {
        hpi_nak(c, seq, HP_NAK_NOT_CONFIGURED);
        return;
    }
    if (c->faults) {
        hpi_nak(c, seq, HP_NAK_FAULTED);
        return;
    }
    if (c->mode != HP_MODE_IDLE || hp_queue_count(&c->queue)) {
        bad_payload(c, seq); /* only when no job is under way */
        return;
    }
    c->plat.homed = 0;
    c->plat.phase = HP_HOME_SEEK;
    c->plat.seek_moved = 0;
    c->have_last_index = 0; /* positions change: the next job starts afresh */
    hpi_ack(c, seq, HP_ACK_APPLIED);
}

static void cmd_clear(hp_core_t *c, uint8_t seq)
{
    if (c->faults && hpi_conditions(c)) {
        hpi_nak(c, seq, HP_NAK_FAULTED);
        return;
    }
    c->faults = 0;
    hpi_ack(c, seq, HP_ACK_APPLIED);
}

void hpi_execute(hp_core_t *c, const hp_frame_t *f, int duplicate)
{
    /* A resend of one of the last 16 changes nothing; the three commands
     * that change nothing anyway are answered as usual. */
    if (duplicate && f->cmd != HP_CMD_STATUS && f->cmd != HP_CMD_STATS &&
        f->cmd != HP_CMD_HEARTBEAT) {
        /* the answer it got the first time (a lost QUEUE_FULL must not turn into
         * "taken"); DUPLICATE when that answer is gone */
        if (!hpi_answer_again(c, f->seq, f->cmd))
            hpi_ack(c, f->seq, HP_ACK_DUPLICATE);
        return;
    }
    switch (f->cmd) {
    case HP_CMD_HELLO:
        reply_hello(c, f->seq);
        break;
    case HP_CMD_CONFIG:
        cmd_config(c, f);
        break;
    case HP_CMD_SETPOINT:
        cmd_setpoint(c, f);
        break;
    case HP_CMD_RUN:
        cmd_run(c, f->seq);
        break;
    case HP_CMD_HOLD:
        hpi_clock_hold(c); /* slows to a stop along the path, then holds */
        hpi_ack(c, f->seq, HP_ACK_APPLIED);
        break;
    case HP_CMD_ABORT:
        hpi_end_job(c);
        c->have_last_index = 0; /* the next job's first index may be any */
        hpi_ack(c, f->seq, HP_ACK_APPLIED);
        break;
    case HP_CMD_CLEAR:
        cmd_clear(c, f->seq);
        break;
    case HP_CMD_ESTOP:
        hpi_latch_fault(c, HP_FAULT_ESTOP);
        hpi_ack(c, f->seq, HP_ACK_APPLIED);
        break;
    case HP_CMD_HEARTBEAT:
        hpi_ack(c, f->seq, HP_ACK_APPLIED);
        break;
    case HP_CMD_STATUS:
        reply_status(c, f->seq);
        break;
    case HP_CMD_STATS:
        reply_stats(c, f->seq);
        break;
    case HP_CMD_HOME:
        cmd_home(c, f->seq);
        break;
    default: /* hpi_check_frame let only known commands through */
        break;
    }
}
