#include "fake_board.h"

#include <math.h>
#include <string.h>

#include "crc.h"
#include "harness.h"
#include "hp_wire.h"

fake_board_t fb;
hp_core_t core;

static uint32_t f_millis(void *ctx)
{
    (void)ctx;
    return fb.now;
}

static void f_read_encoders(void *ctx, int32_t *counts, uint8_t *ok, uint8_t n)
{
    uint8_t i;
    (void)ctx;
    for (i = 0; i < n; i++) {
        counts[i] = fb.enc[i];
        ok[i] = fb.enc_ok[i];
    }
}

static void f_write_motors(void *ctx, const int16_t *permille, uint8_t n)
{
    (void)ctx;
    memcpy(fb.motor, permille, n * sizeof(int16_t));
}

static void f_write_pump(void *ctx, uint8_t enable, uint16_t permille)
{
    (void)ctx;
    fb.pump_on = enable;
    fb.pump_permille = permille;
}

static void f_write_vibrators(void *ctx, uint8_t mask)
{
    (void)ctx;
    fb.vibrators = mask;
}

static uint16_t f_loop_ua(void *ctx)
{
    (void)ctx;
    return fb.loop_ua;
}

static uint8_t f_estop(void *ctx)
{
    (void)ctx;
    return fb.estop;
}

static uint8_t f_uart_tx(void *ctx, uint8_t b)
{
    (void)ctx;
    if (fb.tx_n >= sizeof(fb.tx))
        return 0;
    fb.tx[fb.tx_n++] = b;
    return 1;
}

static void f_platform_steps(void *ctx, int16_t steps, uint8_t pulse_us)
{
    int32_t jump = (int32_t)steps - fb.plat_last;
    (void)ctx;
    if (jump < 0)
        jump = -jump;
    if (jump > fb.plat_max_jump)
        fb.plat_max_jump = jump;
    fb.plat_last = steps;
    fb.plat_pos += steps;
    fb.plat_calls++;
    fb.pulse_us = pulse_us;
}

static uint8_t f_platform_limit(void *ctx)
{
    (void)ctx;
    return (uint8_t)(fb.limit_force || fb.plat_pos <= fb.switch_pos);
}

static uint32_t f_micros(void *ctx)
{
    (void)ctx;
    fb.us_extra += fb.us_tick;
    return fb.now * 1000u + fb.us_extra;
}

static void f_write_brake(void *ctx, uint8_t engaged)
{
    (void)ctx;
    fb.brake = engaged;
    fb.brake_writes++;
}

static void f_lock(void *ctx)
{
    (void)ctx;
    if (fb.locked)
        fb.nested_locks++;
    fb.locked = 1;
    fb.locks++;
}

static void f_unlock(void *ctx)
{
    (void)ctx;
    fb.locked = 0;
}

static const hp_hal_t hal = {
    NULL, 6, f_millis, f_read_encoders, f_write_motors, f_write_pump,
    f_write_vibrators, f_loop_ua, f_estop, f_uart_tx, f_platform_steps, f_platform_limit,
    NULL, 12, HP_RESET_POWER_ON, f_micros, NULL, f_write_brake, f_lock, f_unlock,
};

void fb_reset(void)
{
    uint8_t i;
    memset(&fb, 0, sizeof(fb));
    fb.now = 1000; /* not 0: catches code that treats 0 as "never" */
    for (i = 0; i < HP_MAX_TENDONS; i++)
        fb.enc_ok[i] = HP_ENC_FULL;
    fb.loop_ua = 4000;
    fb.plant_cpms = 3.6;
    fb.brake_holds = 1;
    /* the motors get a nonzero duty so that "off" is an observed write */
    for (i = 0; i < HP_MAX_TENDONS; i++)
        fb.motor[i] = 777;
    fb.pump_on = 1;
    fb.plat_pos = 5000;
    fb.switch_pos = 0;
    hp_core_init(&core, &hal);
}

void fb_feed(const uint8_t *bytes, size_t n)
{
    size_t i;
    for (i = 0; i < n; i++)
        hp_core_rx_byte(&core, bytes[i]);
    hp_core_poll(&core);
}

void fb_send(uint8_t seq, uint8_t cmd, const uint8_t *payload, uint8_t len)
{
    uint8_t buf[HP_FRAME_MAX];
    size_t n = hp_frame_encode(buf, sizeof(buf), seq, cmd, payload, len);
    CHECK(n == (size_t)len + 6u);
    fb_feed(buf, n);
}

/* An independent reading of the reply stream: frames must follow each other
 * with nothing between them and carry a good CRC. */
int fb_reply(reply_t *r)
{
    size_t left = fb.tx_n - fb.tx_read;
    const uint8_t *p = fb.tx + fb.tx_read;
    uint16_t crc;
    if (left == 0)
        return 0;
    if (left < 6 || p[0] != HP_SYNC || left < (size_t)p[1] + 6u) {
        CHECK(!"malformed reply stream");
        fb.tx_read = fb.tx_n;
        return 0;
    }
    crc = hp_crc16(p + 1, (size_t)p[1] + 3u);
    CHECK_EQ(crc, hp_get_u16(p + 4 + p[1]));
    r->len = p[1];
    r->seq = p[2];
    r->cmd = p[3];
    memcpy(r->payload, p + 4, p[1]);
    fb.tx_read += (size_t)p[1] + 6u;
    return 1;
}

void fb_discard(void)
{
    fb.tx_read = fb.tx_n;
}

static void heartbeat(void)
{
    size_t mark = fb.tx_n;
    uint8_t s = fb.seq++;
    fb_send(s, HP_CMD_HEARTBEAT, NULL, 0);
    /* exactly one new frame, ACK APPLIED of s; then take it out of the stream */
    CHECK_EQ(fb.tx_n - mark, 8);
    CHECK(fb.tx[mark + 3] == HP_REPLY_ACK && fb.tx[mark + 4] == s && fb.tx[mark + 5] == 0);
    fb.tx_n = mark;
}

/* the plant over one ms, the duty of the last step held */
static void plant_ms(void)
{
    unsigned i;
    if (!fb.plant)
        return;
    for (i = 0; i < HP_MAX_TENDONS; i++) {
        double u = fb.motor[i] / 1000.0;
        if (fb.inverted[i])
            u = -u;
        if (fb.jam[i] || (fb.brake && fb.brake_holds))
            continue;
        fb.pos[i] += (u + fb.load_permille[i] / 1000.0) * fb.plant_cpms;
        if (!fb.stuck[i])
            fb.enc[i] = (int32_t)floor(fb.pos[i]);
    }
}

void fb_plant(double at)
{
    unsigned i;
    fb.plant = 1;
    for (i = 0; i < HP_MAX_TENDONS; i++) {
        fb.pos[i] = at;
        fb.enc[i] = (int32_t)floor(at);
    }
}

int fb_deenergised(void)
{
    int i;
    for (i = 0; i < 6; i++)
        if (fb.motor[i] != 0)
            return 0;
    return !fb.pump_on && fb.pump_permille == 0 && fb.vibrators == 0 && fb.brake == 1;
}

int fb_realtime(uint8_t seq, uint8_t cmd)
{
    reply_t r;
    size_t mark = fb.tx_read;
    fb_send(seq, cmd, NULL, 0);
    while (fb_reply(&r)) {
        if (r.cmd == HP_REPLY_RT && r.len == 3 && r.payload[0] == seq && r.payload[1] == cmd)
            return r.payload[2];
    }
    (void)mark;
    return -1;
}

int fb_rt(uint8_t cmd)
{
    return fb_realtime(fb.rt_seq++, cmd);
}

void fb_step(uint32_t ms)
{
    while (ms--) {
        plant_ms();
        fb.now++;
        if (fb.keepalive && fb.now % 50u == 0)
            heartbeat();
        hp_core_control_step(&core);
        hp_core_poll(&core);
    }
}

static void expect_reply(uint8_t cmd, uint8_t seq, uint8_t code, int line)
{
    reply_t r;
    if (!fb_reply(&r)) {
        fprintf(stderr, "line %d: no reply (wanted cmd 0x%02x seq %u code %u)\n", line, cmd,
                seq, code);
        hpt_fail();
        return;
    }
    if (r.cmd != cmd || r.len != 2 || r.payload[0] != seq || r.payload[1] != code) {
        fprintf(stderr, "line %d: reply cmd 0x%02x len %u [%u %u], wanted 0x%02x [%u %u]\n",
                line, r.cmd, r.len, r.payload[0], r.payload[1], cmd, seq, code);
        hpt_fail();
    }
}

void expect_ack(uint8_t seq, uint8_t code, int line)
{
    expect_reply(HP_REPLY_ACK, seq, code, line);
}

void expect_nak(uint8_t seq, uint8_t reason, int line)
{
    expect_reply(HP_REPLY_NAK, seq, reason, line);
}

test_cfg_t default_cfg(void)
{
    test_cfg_t c;
    c.n = 6;
    c.min_counts = -100000;
    c.max_counts = 100000;
    c.max_speed_cps = 20000;
    c.max_accel_cps2 = 100000;
    c.kp_q16 = 16384; /* 0.25 per mille per count */
    c.ki_q16 = 0;
    c.kd_q16 = 0;
    c.output_limit = 1000;
    c.control_hz = 1000;
    c.watchdog_ms = 200;
    c.full_scale = 16000;
    c.over = 15000;
    c.runaway = 5000;
    c.signal_loss = 3600;
    c.counts_per_rev = 4096;
    c.turn_bits = 14;
    c.sflags = 0;
    c.nm_per_count = 46019;
    c.pump_dlpm = 500;
    c.hold_limit = 1000;
    c.following_counts = 65535;
    c.following_ms = 65535;
    c.stall_counts = 32767;
    c.stall_ms = 65535;
    c.runaway_counts = 32766;
    c.encoder_step = 65535;
    c.bad_reads = 3;
    c.tension_full = 10000;
    c.tension_limit = 10000;
    return c;
}

uint8_t config_payload(uint8_t *out, const test_cfg_t *c)
{
    uint8_t *w = out, i;
    w = hp_put_u8(w, c->n);
    for (i = 0; i < c->n; i++) {
        w = hp_put_i32(w, c->min_counts);
        w = hp_put_i32(w, c->max_counts);
        w = hp_put_i32(w, c->max_speed_cps);
        w = hp_put_i32(w, c->max_accel_cps2);
    }
    w = hp_put_i32(w, c->kp_q16);
    w = hp_put_i32(w, c->ki_q16);
    w = hp_put_i32(w, c->kd_q16);
    w = hp_put_u16(w, c->output_limit);
    w = hp_put_u16(w, c->control_hz);
    w = hp_put_u16(w, c->watchdog_ms);
    w = hp_put_u16(w, c->full_scale);
    w = hp_put_u16(w, c->over);
    w = hp_put_u16(w, c->runaway);
    w = hp_put_u16(w, c->signal_loss);
    w = hp_put_u32(w, c->counts_per_rev);
    w = hp_put_u8(w, c->turn_bits);
    w = hp_put_u8(w, c->sflags);
    w = hp_put_u32(w, c->nm_per_count);
    w = hp_put_u16(w, c->pump_dlpm);
    w = hp_put_u16(w, c->hold_limit);
    w = hp_put_u16(w, c->following_counts);
    w = hp_put_u16(w, c->following_ms);
    w = hp_put_u16(w, c->stall_counts);
    w = hp_put_u16(w, c->stall_ms);
    w = hp_put_u16(w, c->runaway_counts);
    w = hp_put_u16(w, c->encoder_step);
    w = hp_put_u8(w, c->bad_reads);
    w = hp_put_u16(w, c->tension_full);
    w = hp_put_u16(w, c->tension_limit);
    return (uint8_t)(w - out);
}

void fb_configure_with(const test_cfg_t *cfg)
{
    uint8_t p[HP_MAX_PAYLOAD], v = 1;
    reply_t r;
    uint8_t len = config_payload(p, cfg);
    fb_send(0, HP_CMD_HELLO, &v, 1);
    CHECK(fb_reply(&r) && r.cmd == HP_REPLY_HELLO);
    fb_send(1, HP_CMD_CONFIG, p, len);
    EXPECT_ACK(1, HP_ACK_APPLIED);
    fb.seq = 2;
    fb.keepalive = 1;
}

void fb_configure(void)
{
    test_cfg_t c = default_cfg();
    fb_configure_with(&c);
}

uint8_t setpoint_payload(uint8_t *out, uint32_t index, uint32_t t_ms, uint8_t n,
                         const int32_t *counts, int32_t all, uint16_t pump, uint8_t flags)
{
    uint8_t *w = out, i;
    w = hp_put_u32(w, index);
    w = hp_put_u32(w, t_ms);
    for (i = 0; i < n; i++)
        w = hp_put_i32(w, counts ? counts[i] : all);
    w = hp_put_u16(w, pump);
    w = hp_put_u8(w, flags);
    return (uint8_t)(w - out);
}
