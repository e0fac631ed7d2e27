/* The safety stops: travel and speed limits (commanded and measured),
 * watchdog timing, e-stop, encoder errors, pressure, the pump, CLEAR. */
#include "fake_board.h"
#include "harness.h"

#define seq fb.seq
static uint32_t next_index;

static void send_sp(uint32_t index, uint32_t t_ms, int32_t all, uint16_t pump, uint8_t flags)
{
    uint8_t p[64];
    uint8_t len = setpoint_payload(p, index, t_ms, 6, NULL, all, pump, flags);
    fb_send(seq++, HP_CMD_SETPOINT, p, len);
}

static void send_cmd(uint8_t cmd)
{
    fb_send(seq++, cmd, NULL, 0);
}

static void start(void)
{
    fb_reset();
    fb_configure();
    next_index = 0;
}

static int motors_off(void)
{
    int i;
    for (i = 0; i < 6; i++)
        if (fb.motor[i] != 0)
            return 0;
    return !fb.pump_on && fb.pump_permille == 0 && fb.vibrators == 0;
}

/* A short running job with the pump on, so that "stops" are visible. */
static void running_job(void)
{
    send_sp(next_index++, 0, 0, 400, HP_FLAG_PUMP | HP_FLAG_VIB1);
    EXPECT_ACK(seq - 1, HP_ACK_APPLIED);
    send_sp(next_index++, 1000, 5000, 400, HP_FLAG_PUMP | HP_FLAG_VIB1);
    EXPECT_ACK(seq - 1, HP_ACK_APPLIED);
    send_cmd(HP_CMD_RUN);
    EXPECT_ACK(seq - 1, HP_ACK_APPLIED);
    fb_step(100);
    CHECK(fb.motor[0] > 0);
    CHECK(fb.pump_on && fb.pump_permille == 400);
    CHECK_EQ(fb.vibrators, 1);
}

static void test_travel_limit(void)
{
    start();
    running_job();
    send_sp(2, 1100, 100001, 0, 0); /* max_counts is 100000 */
    EXPECT_NAK(seq - 1, HP_NAK_LIMIT);
    CHECK_EQ(hp_core_faults(&core), HP_FAULT_LIMIT);
    CHECK(motors_off()); /* at once, not at the next step */
    fb_step(5);
    CHECK(motors_off());
    CHECK_EQ(hp_core_state(&core), HP_STATE_FAULTED);
    CHECK_EQ(hp_queue_count(&core.queue), 0);
    /* latched: more set-points are refused until CLEAR */
    send_sp(2, 1100, 0, 0, 0);
    EXPECT_NAK(seq - 1, HP_NAK_FAULTED);
    send_cmd(HP_CMD_RUN);
    EXPECT_NAK(seq - 1, HP_NAK_FAULTED);
    send_cmd(HP_CMD_CLEAR); /* a commanded limit leaves no condition behind */
    EXPECT_ACK(seq - 1, HP_ACK_APPLIED);
    CHECK_EQ(hp_core_state(&core), HP_STATE_IDLE);
    /* the index rule restarts after the last applied set-point (index 0) */
    send_sp(0, 100, 0, 0, 0);
    EXPECT_ACK(seq - 1, HP_ACK_DUPLICATE);
    send_sp(1, 100, 0, 0, 0);
    EXPECT_ACK(seq - 1, HP_ACK_APPLIED);
    /* the lower limit too, exactly at the limit is allowed */
    send_sp(2, 10100, -100000, 0, 0);
    EXPECT_ACK(seq - 1, HP_ACK_APPLIED);
    send_sp(3, 20100, -100001, 0, 0);
    EXPECT_NAK(seq - 1, HP_NAK_LIMIT);
}

static void test_speed_limit(void)
{
    start();
    send_sp(0, 1000, 0, 0, 0);
    EXPECT_ACK(seq - 1, HP_ACK_APPLIED);
    /* 20000 counts/s max: 2000 counts in 100 ms is exactly the limit */
    send_sp(1, 1100, 2000, 0, 0);
    EXPECT_ACK(seq - 1, HP_ACK_APPLIED);
    send_sp(2, 1200, 4001, 0, 0);
    EXPECT_NAK(seq - 1, HP_NAK_LIMIT);
    CHECK_EQ(hp_core_faults(&core), HP_FAULT_SPEED);
    CHECK(motors_off());
    send_cmd(HP_CMD_CLEAR);
    EXPECT_ACK(seq - 1, HP_ACK_APPLIED);

    /* no predecessor: at most one control period at max speed (20 counts)
     * from where the tendons are */
    fb.enc[3] = 500;
    fb_step(1);
    {
        uint8_t p[64];
        int32_t c[6] = {0, 0, 0, 520, 0, 0};
        uint8_t len = setpoint_payload(p, 7, 0, 6, c, 0, 0, 0);
        fb_send(seq++, HP_CMD_SETPOINT, p, len);
        EXPECT_ACK(seq - 1, HP_ACK_APPLIED);
        send_cmd(HP_CMD_ABORT);
        EXPECT_ACK(seq - 1, HP_ACK_APPLIED);
        c[3] = 521;
        len = setpoint_payload(p, 7, 0, 6, c, 0, 0, 0);
        fb_send(seq++, HP_CMD_SETPOINT, p, len);
        EXPECT_NAK(seq - 1, HP_NAK_LIMIT);
        CHECK_EQ(hp_core_faults(&core), HP_FAULT_SPEED);
    }
}

static void test_time_order(void)
{
    start();
    send_sp(0, 1000, 0, 0, 0);
    EXPECT_ACK(seq - 1, HP_ACK_APPLIED);
    send_sp(1, 1000, 0, 0, 0); /* t_ms must increase */
    EXPECT_NAK(seq - 1, HP_NAK_BAD_PAYLOAD);
    send_sp(1, 1010, 0, 1001, 0); /* pump above 1000 per mille */
    EXPECT_NAK(seq - 1, HP_NAK_BAD_PAYLOAD);
    send_sp(1, 1010, 0, 0, 0x08); /* an undefined flag */
    EXPECT_NAK(seq - 1, HP_NAK_BAD_PAYLOAD);
    CHECK_EQ(hp_core_faults(&core), 0);
    CHECK_EQ(hp_queue_count(&core.queue), 1);
}

static void test_measured_limit_and_clear(void)
{
    start();
    running_job();
    fb.enc[2] = 100001; /* the tendon slipped past its travel */
    fb_step(1);
    CHECK_EQ(hp_core_faults(&core), HP_FAULT_LIMIT);
    CHECK(motors_off());
    send_cmd(HP_CMD_CLEAR);
    EXPECT_NAK(seq - 1, HP_NAK_FAULTED); /* still outside */
    CHECK_EQ(hp_core_faults(&core), HP_FAULT_LIMIT);
    fb.enc[2] = 100000;
    fb_step(1);
    send_cmd(HP_CMD_CLEAR);
    EXPECT_ACK(seq - 1, HP_ACK_APPLIED);
    CHECK_EQ(hp_core_faults(&core), 0);
}

static void test_encoder_error(void)
{
    start();
    running_job();
    fb.enc_ok[4] = 0;
    fb_step(1);
    CHECK_EQ(hp_core_faults(&core), HP_FAULT_ENCODER);
    CHECK(motors_off());
    send_cmd(HP_CMD_CLEAR);
    EXPECT_NAK(seq - 1, HP_NAK_FAULTED);
    fb.enc_ok[4] = 1;
    fb_step(1);
    send_cmd(HP_CMD_CLEAR);
    EXPECT_ACK(seq - 1, HP_ACK_APPLIED);
}

static void test_watchdog_timing(void)
{
    uint8_t bad[6] = {0xa5, 0x00, 0x09, 0x09, 0x00, 0x00};
    uint32_t k;
    start();
    running_job();
    fb.keepalive = 0;
    /* good frame at T; the control step at T + 199 is fine, T + 200 faults */
    send_cmd(HP_CMD_HEARTBEAT);
    EXPECT_ACK(seq - 1, HP_ACK_APPLIED);
    for (k = 1; k < 100; k++)
        fb_step(1);
    fb_feed(bad, sizeof bad); /* a bad CRC does not feed the watchdog */
    EXPECT_NAK(0, HP_NAK_CRC);
    fb_step(100);
    CHECK_EQ(hp_core_faults(&core), 0);
    CHECK(fb.motor[0] > 0);
    fb_step(1);
    CHECK_EQ(hp_core_faults(&core), HP_FAULT_WATCHDOG);
    CHECK(motors_off());
    /* latched until CLEAR, which the frame carrying it makes possible */
    send_cmd(HP_CMD_CLEAR);
    EXPECT_ACK(seq - 1, HP_ACK_APPLIED);
    CHECK_EQ(hp_core_faults(&core), 0);
    /* frames that are not in the window still prove the link alive */
    fb_step(150);
    fb_send((uint8_t)(seq + 40), HP_CMD_HEARTBEAT, NULL, 0);
    EXPECT_NAK((uint8_t)(seq + 40), HP_NAK_OUT_OF_WINDOW);
    fb_step(199);
    CHECK_EQ(hp_core_faults(&core), 0);
    fb_step(1);
    CHECK_EQ(hp_core_faults(&core), HP_FAULT_WATCHDOG);
}

static void test_watchdog_not_armed_before_first_frame(void)
{
    fb_reset();
    fb_step(1000);
    CHECK_EQ(hp_core_faults(&core), 0);
}

static void test_estop(void)
{
    start();
    running_job();
    fb.estop = 1;
    fb_step(1);
    CHECK_EQ(hp_core_faults(&core), HP_FAULT_ESTOP);
    CHECK(motors_off());
    send_cmd(HP_CMD_CLEAR);
    EXPECT_NAK(seq - 1, HP_NAK_FAULTED); /* still pressed */
    fb.estop = 0;
    send_cmd(HP_CMD_CLEAR);
    EXPECT_ACK(seq - 1, HP_ACK_APPLIED);
    /* the command latches the same fault */
    running_job();
    send_cmd(HP_CMD_ESTOP);
    EXPECT_ACK(seq - 1, HP_ACK_APPLIED);
    CHECK_EQ(hp_core_faults(&core), HP_FAULT_ESTOP);
    CHECK(motors_off());
    send_cmd(HP_CMD_CLEAR);
    EXPECT_ACK(seq - 1, HP_ACK_APPLIED);
}

static void test_pump_logic(void)
{
    start();
    running_job();
    send_cmd(HP_CMD_HOLD); /* the hose slows to a stop: so does the concrete */
    EXPECT_ACK(seq - 1, HP_ACK_APPLIED);
    fb_step(25); /* 5000 c/s at 100000 c/s^2: a 50 ms ramp, half-way now */
    CHECK(fb.pump_on);
    CHECK_NEAR(fb.pump_permille, 200, 8);
    fb_step(30);
    CHECK_EQ(hp_core_state(&core), HP_STATE_HOLDING);
    CHECK(!fb.pump_on);
    CHECK(fb.motor[0] > 0); /* but the tendons hold their target */
    send_cmd(HP_CMD_RUN);
    EXPECT_ACK(seq - 1, HP_ACK_APPLIED);
    fb_step(25);
    CHECK(fb.pump_on);
    CHECK_NEAR(fb.pump_permille, 200, 8);
    fb_step(30);
    CHECK(fb.pump_on && fb.pump_permille == 400);
    fb_step(1000); /* the last set-point is applied: underrun, pump off */
    CHECK_EQ(core.last_applied_index, next_index - 1);
    CHECK(!fb.pump_on);
}

static void test_pump_follows_flags(void)
{
    start();
    /* vibrator 2 only: the pump stays off whatever pump_permille says */
    send_sp(0, 0, 0, 300, HP_FLAG_VIB2);
    EXPECT_ACK(seq - 1, HP_ACK_APPLIED);
    send_sp(1, 1000, 0, 300, HP_FLAG_VIB2 | HP_FLAG_PUMP);
    EXPECT_ACK(seq - 1, HP_ACK_APPLIED);
    send_cmd(HP_CMD_RUN);
    EXPECT_ACK(seq - 1, HP_ACK_APPLIED);
    fb_step(10);
    CHECK(!fb.pump_on);
    CHECK_EQ(fb.pump_permille, 0);
    CHECK_EQ(fb.vibrators, 2);
}

static void test_over_pressure(void)
{
    start();
    running_job();
    fb.loop_ua = 4000 + 15000; /* 1 mbar per uA: 15000 mbar is the limit */
    fb_step(200);
    CHECK_EQ(hp_core_faults(&core) & HP_FAULT_OVER_PRESSURE, 0);
    fb.loop_ua = 4000 + 15001;
    fb_step(1);
    CHECK(hp_core_faults(&core) & HP_FAULT_OVER_PRESSURE);
    CHECK(motors_off());
    send_cmd(HP_CMD_CLEAR);
    EXPECT_NAK(seq - 1, HP_NAK_FAULTED);
}

static void test_signal_loss(void)
{
    start();
    fb.loop_ua = 3600;
    fb_step(20);
    CHECK_EQ(hp_core_faults(&core), 0);
    fb.loop_ua = 3599; /* a broken loop reads below 4 mA */
    fb_step(1);
    CHECK_EQ(hp_core_faults(&core), HP_FAULT_PRESSURE_SIGNAL);
    send_cmd(HP_CMD_CLEAR);
    EXPECT_NAK(seq - 1, HP_NAK_FAULTED);
    fb.loop_ua = 4000;
    fb_step(1);
    send_cmd(HP_CMD_CLEAR);
    EXPECT_ACK(seq - 1, HP_ACK_APPLIED);
}

/* A ramp of rate mbar/s from 2 bar, 1 ms per step, for ms steps. */
static void ramp(uint32_t rate, uint32_t ms)
{
    uint32_t k;
    for (k = 1; k <= ms; k++) {
        fb.loop_ua = (uint16_t)(4000 + 2000 + rate * k / 1000);
        fb_step(1);
    }
}

static void test_runaway(void)
{
    /* runaway_mbar_per_s 5000, measured over 100 ms */
    start();
    fb.loop_ua = 6000;
    fb_step(200);
    ramp(5000, 300); /* exactly the limit: 500 mbar in every 100 ms */
    CHECK_EQ(hp_core_faults(&core), 0);
    fb.loop_ua = 6000;
    fb_step(200);
    send_cmd(HP_CMD_CLEAR); /* the drop above was no fault either */
    EXPECT_ACK(seq - 1, HP_ACK_APPLIED);
    CHECK_EQ(hp_core_faults(&core), 0);
    ramp(5200, 300);
    CHECK_EQ(hp_core_faults(&core), HP_FAULT_PRESSURE_RUNAWAY);
    fb_step(1); /* still rising as fast in the window: CLEAR refused */
    send_cmd(HP_CMD_CLEAR);
    EXPECT_NAK(seq - 1, HP_NAK_FAULTED);
    fb_step(150); /* steady now */
    send_cmd(HP_CMD_CLEAR);
    EXPECT_ACK(seq - 1, HP_ACK_APPLIED);
}

static void test_nothing_moves_unconfigured(void)
{
    fb_reset();
    fb.enc[0] = 123;
    fb_step(3);
    CHECK(motors_off());
    CHECK_EQ(core.enc[0], 123); /* but the encoders are read, for zeroing */
}

void suite_safety(void)
{
    RUN(test_travel_limit);
    RUN(test_speed_limit);
    RUN(test_time_order);
    RUN(test_measured_limit_and_clear);
    RUN(test_encoder_error);
    RUN(test_watchdog_timing);
    RUN(test_watchdog_not_armed_before_first_frame);
    RUN(test_estop);
    RUN(test_pump_logic);
    RUN(test_pump_follows_flags);
    RUN(test_over_pressure);
    RUN(test_signal_loss);
    RUN(test_runaway);
    RUN(test_nothing_moves_unconfigured);
}
