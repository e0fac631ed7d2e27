/* The fault policy (docs/safety.md) on the core: which faults hold the hose
 * (the job stops along its path, the motors keep the target, pump and
 * vibrators off) and which de-energise it (motors off, brakes engaged); the
 * limits (commanded and measured), the watchdog (a job under way, an idle
 * board), the e-stop, the encoder's checks (a bad word, the rate limit, the
 * turn count), the detectors (following error, stall, runaway) on the fake
 * board's plant, the pressure stops and the median that a noisy sample does
 * not pass, the hold output limit, the tension estimate, CLEAR. */
#include "fake_board.h"
#include "harness.h"
#include "hp_wire.h"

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

/* The detectors as a rig would set them, on the fake board's plant (a
 * capstan at 3.6 counts/ms at full duty, no inertia), with a stiff loop:
 * kp 10 per mille a count, no integral. */
static test_cfg_t rig_cfg(void)
{
    test_cfg_t c = default_cfg();
    c.kp_q16 = 10 * 65536;
    c.max_speed_cps = 3000;
    c.max_accel_cps2 = 10000;
    c.following_counts = 400;
    c.following_ms = 200;
    c.stall_counts = 5;
    c.stall_ms = 300;
    c.runaway_counts = 100;
    c.encoder_step = 20;
    return c;
}

static void start_rig(const test_cfg_t *c)
{
    fb_reset();
    fb_plant(0.0);
    fb_configure_with(c);
    next_index = 0;
}

/* motors driven, pump and vibrators off, brakes released */
static int holding(void)
{
    return core.energised && fb.brake == 0 && !fb.pump_on && fb.pump_permille == 0 &&
           fb.vibrators == 0;
}

/* A short running job with the pump on, so that "stops" are visible:
 * 0 -> 5000 counts over 1 s (5 counts/ms: a stop takes 50 ms and 25 job ms). */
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

/* After a fault that holds, during a job at 5 counts/ms: the pump and the
 * vibrators stop at once, the job clock slows to a stop along the path (the
 * targets on the interpolated path), then the job ends and the target is
 * held, motors driven, brakes released. */
static void check_stops_along_the_path_and_holds(uint32_t faults)
{
    uint32_t k, job0 = core.job_ms;
    int32_t held;
    int on_path = 1;
    CHECK_EQ(hp_core_faults(&core), faults);
    CHECK(!fb.pump_on && fb.vibrators == 0); /* at once, not at the next step */
    CHECK(core.stopping);
    for (k = 0; k < 100; k++) {
        fb_step(1);
        if (core.target[0] != hp_lerp_counts(0, 5000, 0, 1000, core.job_ms))
            on_path = 0;
        CHECK(holding());
    }
    CHECK(on_path);
    CHECK(!core.stopping);
    CHECK_EQ(hp_core_state(&core), HP_STATE_FAULTED);
    CHECK_EQ(hp_queue_count(&core.queue), 0);
    /* T = 5000 c/s over 100 000 c/s^2 = 50 ms, covering 25 ms of the path */
    CHECK_NEAR(core.job_ms - job0, 25, 1);
    held = core.target[0];
    fb_step(300);
    CHECK_EQ(core.target[0], held);
    CHECK(holding());
    CHECK(fb.motor[0] > 0); /* the encoders sit at 0: the loop pulls towards held */
}

static void test_travel_limit(void)
{
    start();
    running_job();
    send_sp(2, 1100, 100001, 0, 0); /* max_counts is 100000 */
    EXPECT_NAK(seq - 1, HP_NAK_LIMIT);
    check_stops_along_the_path_and_holds(HP_FAULT_LIMIT);
    /* latched: more set-points are refused until CLEAR */
    send_sp(2, 1100, 0, 0, 0);
    EXPECT_NAK(seq - 1, HP_NAK_FAULTED);
    send_cmd(HP_CMD_RUN);
    EXPECT_NAK(seq - 1, HP_NAK_FAULTED);
    CHECK_EQ(fb_rt(HP_CMD_CLEAR), 0); /* a commanded limit leaves no condition behind */
    CHECK_EQ(hp_core_state(&core), HP_STATE_IDLE);
    CHECK(holding());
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
    CHECK(holding()); /* not running: the job ends at once, the board holds */
    CHECK_EQ(hp_queue_count(&core.queue), 0);
    CHECK_EQ(fb_rt(HP_CMD_CLEAR), 0);
    /* running: the job stops along its path */
    start();
    running_job();
    send_sp(2, 1100, 7001, 0, 0); /* 2001 counts after the last queued, in 100 ms */
    EXPECT_NAK(seq - 1, HP_NAK_LIMIT);
    check_stops_along_the_path_and_holds(HP_FAULT_SPEED);
    CHECK_EQ(fb_rt(HP_CMD_CLEAR), 0);

    /* no predecessor: at most one control period at max speed (20 counts)
     * from where the tendons are */
    start();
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
        CHECK(holding()); /* not running: held at once */
        CHECK_EQ(hp_queue_count(&core.queue), 0);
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

/* A tendon measured past its travel: LIMIT, held (the loop pulls it back
 * towards its target inside the travel); CLEAR waits until it is back. */
static void test_measured_limit_and_clear(void)
{
    test_cfg_t c = default_cfg();
    c.min_counts = -1000;
    c.max_counts = 1000;
    fb_reset();
    fb_configure_with(&c);
    fb.enc[2] = 990;
    fb_step(1);
    CHECK_EQ(hp_core_faults(&core), 0);
    fb.enc[2] = 1001; /* the tendon slipped past its travel */
    fb_step(6);       /* each tendon's travel is judged every n = 6 steps */
    CHECK_EQ(hp_core_faults(&core), HP_FAULT_LIMIT);
    CHECK(holding());
    CHECK(fb.motor[2] < 0); /* towards the target (0, where CONFIG found it) */
    CHECK_EQ(fb_rt(HP_CMD_CLEAR), HP_NAK_FAULTED); /* still outside */
    CHECK_EQ(hp_core_faults(&core), HP_FAULT_LIMIT);
    fb.enc[2] = 1000;
    fb_step(1);
    CHECK_EQ(fb_rt(HP_CMD_CLEAR), 0);
    CHECK_EQ(hp_core_faults(&core), 0);
}

/* One bad encoder word is not used (the loop runs on the last good read) and
 * is no fault; encoder_bad_reads (3) in a row latch ENCODER, which
 * de-energises: motors off, brakes engaged, the job ended. CLEAR waits for a
 * good read and holds again where the encoders are. */
static void test_encoder_error(void)
{
    start();
    running_job();
    fb.enc[4] = 7;
    fb_step(1);
    CHECK_EQ(core.enc[4], 7);
    fb.enc_ok[4] = HP_ENC_BAD;
    fb.enc[4] = 12345; /* whatever a bad word says */
    fb_step(2);
    CHECK_EQ(hp_core_faults(&core), 0);
    CHECK_EQ(core.enc[4], 7); /* the last good read */
    CHECK(fb.motor[4] > 0 && fb.pump_on);
    fb.enc_ok[4] = HP_ENC_FULL;
    fb.enc[4] = 8;
    fb_step(1);
    CHECK_EQ(core.enc[4], 8);
    fb.enc_ok[4] = HP_ENC_BAD;
    fb_step(2);
    CHECK_EQ(hp_core_faults(&core), 0);
    fb_step(1); /* the third in a row */
    CHECK_EQ(hp_core_faults(&core), HP_FAULT_ENCODER);
    CHECK(fb_deenergised());
    CHECK_EQ(hp_queue_count(&core.queue), 0);
    CHECK_EQ(hp_core_status_flags(&core) & HP_SF_DEENERGISED, HP_SF_DEENERGISED);
    fb_step(50);
    CHECK(fb_deenergised());
    CHECK_EQ(fb_rt(HP_CMD_CLEAR), HP_NAK_FAULTED);
    fb.enc_ok[4] = HP_ENC_FULL;
    fb.enc[4] = 40;
    fb_step(1);
    CHECK_EQ(fb_rt(HP_CMD_CLEAR), 0);
    CHECK(holding());
    CHECK_EQ(core.target[4], 40); /* held where the hose is now */
    CHECK_EQ(core.target[0], fb.enc[0]);
}

/* A word that passed its check bits but moved further than
 * encoder_step_counts a ms since the last good read is a bad read: a random
 * word is rejected, a read after it is judged against the last good one with
 * the time since (the allowance grows), and a jump that stays (the encoder
 * slipped on its shaft) is three bad reads: ENCODER. */
static void test_encoder_rate_limit(void)
{
    test_cfg_t c = rig_cfg();
    start_rig(&c);
    fb.plant = 0; /* the test sets the encoders */
    fb.enc[1] = 100; /* CONFIG read 0: 100 counts in 1 ms is over 20, rejected */
    fb_step(1);
    CHECK_EQ(hp_core_faults(&core), 0); /* one bad read is no fault */
    CHECK_EQ(core.enc[1], 0);
    fb.enc[1] = 19;
    fb_step(1);
    CHECK_EQ(core.enc[1], 19); /* 19 counts in 2 ms since the last good read */
    fb.enc[1] = 39;
    fb_step(1);
    CHECK_EQ(core.enc[1], 39);
    fb.enc[1] = 39 + 3000; /* a random word that passed its check bits */
    fb_step(1);
    CHECK_EQ(core.enc[1], 39);
    fb.enc[1] = 39 + 40; /* 40 counts in 2 ms: within the allowance */
    fb_step(1);
    CHECK_EQ(core.enc[1], 79);
    CHECK_EQ(hp_core_faults(&core), 0);
    fb.enc[1] = 79 + 5000; /* slipped, and stays */
    fb_step(2);
    CHECK_EQ(hp_core_faults(&core), 0);
    fb_step(1);
    CHECK_EQ(hp_core_faults(&core), HP_FAULT_ENCODER);
    CHECK(fb_deenergised());
    /* de-energised, the hose may move: the next good word is taken as it is,
     * and CLEAR holds there */
    fb_step(1);
    CHECK_EQ(core.enc[1], 79 + 5000);
    CHECK_EQ(fb_rt(HP_CMD_CLEAR), 0);
    CHECK_EQ(core.target[1], 79 + 5000);
}

/* A full read whose turn count disagrees with the wraps: once is a bad word
 * (the counts from the wraps are used), twice in a row is an encoder that
 * lost its turns: TURNS, de-energised. */
static void test_turn_count_mismatch(void)
{
    start();
    running_job();
    fb.enc_ok[2] = HP_ENC_TURNS;
    fb_step(1);
    fb.enc_ok[2] = HP_ENC_OK;
    fb_step(3);
    fb.enc_ok[2] = HP_ENC_FULL; /* agreed: the mismatch was a bad word */
    fb_step(1);
    fb.enc_ok[2] = HP_ENC_TURNS;
    fb_step(1);
    CHECK_EQ(hp_core_faults(&core), 0);
    fb.enc_ok[2] = HP_ENC_OK; /* position reads between full ones do not reset it */
    fb_step(5);
    CHECK_EQ(hp_core_faults(&core), 0);
    fb.enc_ok[2] = HP_ENC_TURNS;
    fb_step(1);
    CHECK_EQ(hp_core_faults(&core), HP_FAULT_TURNS);
    CHECK(fb_deenergised());
    CHECK_EQ(fb_rt(HP_CMD_CLEAR), HP_NAK_FAULTED); /* the encoder still disagrees */
    fb.enc_ok[2] = HP_ENC_FULL;
    fb_step(1);
    CHECK_EQ(fb_rt(HP_CMD_CLEAR), 0);
}

/* A jammed tendon during a move: the target runs on, the error passes
 * following_counts (400) and stays over it for following_ms (200):
 * FOLLOWING, de-energised, at the first step 200 ms after it passed. */
static void test_following_error(void)
{
    test_cfg_t c = rig_cfg();
    uint32_t k, over_at = 0, fault_at = 0;
    c.stall_ms = 60000; /* only the following error here */
    start_rig(&c);
    send_sp(0, 1000, 0, 0, 0);
    EXPECT_ACK(seq - 1, HP_ACK_APPLIED);
    for (k = 1; k <= 40; k++) {
        send_sp(k, 1000 + 50 * k, (int32_t)(100 * k), 0, 0); /* 2 counts/ms */
        EXPECT_ACK(seq - 1, HP_ACK_APPLIED);
    }
    send_cmd(HP_CMD_RUN);
    EXPECT_ACK(seq - 1, HP_ACK_APPLIED);
    fb_step(300);
    CHECK_EQ(hp_core_faults(&core), 0);
    CHECK(fb.enc[3] > 500 && fb.enc[3] - core.target[3] < 60); /* following, lagging a little */
    fb.jam[3] = 1;
    for (k = 0; k < 1000 && !fault_at; k++) {
        fb_step(1);
        if (!over_at && core.target[3] - fb.enc[3] > 400)
            over_at = fb.now;
        if (hp_core_faults(&core))
            fault_at = fb.now;
    }
    CHECK_EQ(hp_core_faults(&core), HP_FAULT_FOLLOWING);
    CHECK(over_at > 0);
    /* following_ms after the error passed the threshold, within the six ms
     * the detectors take to come round to this tendon (once on each side) */
    CHECK(fault_at - over_at >= 200 - 6 && fault_at - over_at <= 200 + 12);
    CHECK(fb_deenergised());
    CHECK_EQ(hp_core_status_flags(&core) & HP_SF_DEENERGISED, HP_SF_DEENERGISED);
}

/* A jammed tendon whose loop saturates: no motion beyond stall_counts (5)
 * for stall_ms (300) while |duty| is at the limit: STALL, de-energised. */
static void test_stall(void)
{
    test_cfg_t c = rig_cfg();
    uint32_t k, sat_at = 0, fault_at = 0;
    c.following_counts = 60000; /* only the stall here */
    start_rig(&c);
    fb.jam[1] = 1;
    send_sp(0, 1000, 0, 0, 0);
    EXPECT_ACK(seq - 1, HP_ACK_APPLIED);
    for (k = 1; k <= 40; k++) {
        send_sp(k, 1000 + 50 * k, (int32_t)(100 * k), 0, 0);
        EXPECT_ACK(seq - 1, HP_ACK_APPLIED);
    }
    send_cmd(HP_CMD_RUN);
    EXPECT_ACK(seq - 1, HP_ACK_APPLIED);
    for (k = 0; k < 2000 && !fault_at; k++) {
        fb_step(1);
        if (!sat_at && fb.motor[1] == 1000)
            sat_at = fb.now;
        if (hp_core_faults(&core))
            fault_at = fb.now;
    }
    CHECK_EQ(hp_core_faults(&core), HP_FAULT_STALL);
    CHECK(sat_at > 0);
    CHECK(fault_at - sat_at >= 300 - 6 && fault_at - sat_at <= 300 + 12); /* as above */
    CHECK(fb_deenergised());
}

/* An encoder that stops following its capstan (a slipping coupling, a frozen
 * chip: its words stay valid): the loop sees no motion and saturates while
 * the capstan turns on unseen; the reading stays within stall_counts (5) for
 * stall_ms (300) at the limit: STALL, de-energised, the brakes stop the
 * capstan. Not a following error first (its threshold relaxed here as a jam's
 * is in test_stall), not a runaway (the reading never moves against the drive). */
static void test_stuck_encoder(void)
{
    test_cfg_t c = rig_cfg();
    uint32_t k, sat_at = 0, fault_at = 0;
    double at_fault;
    c.following_counts = 60000;
    start_rig(&c);
    send_sp(0, 1000, 0, 0, 0);
    EXPECT_ACK(seq - 1, HP_ACK_APPLIED);
    for (k = 1; k <= 40; k++) {
        send_sp(k, 1000 + 50 * k, (int32_t)(100 * k), 0, 0);
        EXPECT_ACK(seq - 1, HP_ACK_APPLIED);
    }
    send_cmd(HP_CMD_RUN);
    EXPECT_ACK(seq - 1, HP_ACK_APPLIED);
    fb_step(300);
    CHECK_EQ(hp_core_faults(&core), 0);
    CHECK(fb.enc[4] > 500); /* following its target */
    fb.stuck[4] = 1;
    for (k = 0; k < 2000 && !fault_at; k++) {
        fb_step(1);
        if (!sat_at && fb.motor[4] == 1000)
            sat_at = fb.now;
        if (hp_core_faults(&core))
            fault_at = fb.now;
    }
    CHECK_EQ(hp_core_faults(&core), HP_FAULT_STALL);
    CHECK(sat_at > 0);
    CHECK(fault_at - sat_at >= 300 - 6 && fault_at - sat_at <= 300 + 12);
    CHECK(fb_deenergised());
    /* the capstan turned on at full duty (3.6 counts/ms) for the stall's time:
     * the hose moved ~1000 counts the board never saw */
    CHECK(fb.pos[4] - fb.enc[4] > 3.6 * 300 * 0.9);
    at_fault = fb.pos[4];
    fb_step(100);
    CHECK_EQ(fb.pos[4], at_fault); /* the brake holds it */
}

/* A motor wired backwards: the loop drives towards the target, the tendon
 * moves away; the motion against the drive passes runaway_counts (100):
 * RUNAWAY, de-energised, the brakes stop the tendon. */
static void test_runaway_inverted_motor(void)
{
    test_cfg_t c = rig_cfg();
    uint32_t k;
    double start_pos;
    start_rig(&c);
    fb.inverted[2] = 1;
    send_sp(0, 1000, 0, 0, 0);
    EXPECT_ACK(seq - 1, HP_ACK_APPLIED);
    send_sp(1, 2000, 2000, 0, 0);
    EXPECT_ACK(seq - 1, HP_ACK_APPLIED);
    send_cmd(HP_CMD_RUN);
    EXPECT_ACK(seq - 1, HP_ACK_APPLIED);
    start_pos = fb.pos[2];
    for (k = 0; k < 1000 && !hp_core_faults(&core); k++)
        fb_step(1);
    CHECK_EQ(hp_core_faults(&core), HP_FAULT_RUNAWAY);
    /* it ran the wrong way, caught early: the growth of |e| (the tendon's
     * motion away and the target's, 2 counts/ms) passed runaway_counts (100)
     * after |duty| reached 250 (an error of 25 counts at kp 10), seen within a
     * look of six ms (the detectors run one tendon a step) */
    CHECK(fb.pos[2] < start_pos);
    CHECK(start_pos - fb.pos[2] > 25 && start_pos - fb.pos[2] <= 100); /* 74.5 */
    CHECK(fb_deenergised());
    start_pos = fb.pos[2];
    fb_step(100);
    CHECK_EQ(fb.pos[2], start_pos); /* held by the brake */
    /* the other tendons followed their targets: no fault of theirs */
    CHECK(fb.enc[0] > 0);
}

/* A tension stronger than the motor (the load's duty 1.2 x full scale,
 * paying out): holding, the loop saturates hauling in while the tendon
 * pays out: RUNAWAY, the brakes take the load. */
static void test_runaway_overload(void)
{
    test_cfg_t c = rig_cfg();
    uint32_t k;
    start_rig(&c);
    fb_step(10);
    CHECK(holding());
    fb.load_permille[5] = 1200.0;
    for (k = 0; k < 2000 && !hp_core_faults(&core); k++)
        fb_step(1);
    CHECK_EQ(hp_core_faults(&core), HP_FAULT_RUNAWAY);
    CHECK(fb_deenergised());
    /* runaway_counts (100) paid out while saturated, and the 25 before it was */
    CHECK(fb.pos[5] >= 100 && fb.pos[5] <= 100 + 25 + 3.6);
    /* a load the motor holds is no fault: half the full duty */
    start_rig(&c);
    fb.load_permille[5] = 500.0;
    fb_step(3000);
    CHECK_EQ(hp_core_faults(&core), 0);
    CHECK_NEAR(fb.motor[5], -500, 10);
}

/* A normal move on the rig: the detectors stay quiet. */
static void test_no_false_alarm_on_a_move(void)
{
    test_cfg_t c = rig_cfg();
    uint32_t k;
    start_rig(&c);
    send_sp(0, 1000, 0, 0, 0);
    EXPECT_ACK(seq - 1, HP_ACK_APPLIED);
    for (k = 1; k <= 60; k++) { /* up at 2.5 counts/ms and back */
        int32_t x = (int32_t)(k <= 30 ? 50 * k : 50 * (60 - k));
        send_sp(k, 1000 + 20 * k, x, 0, 0);
        EXPECT_ACK(seq - 1, HP_ACK_APPLIED);
    }
    send_cmd(HP_CMD_RUN);
    EXPECT_ACK(seq - 1, HP_ACK_APPLIED);
    fb_step(2500);
    CHECK_EQ(hp_core_faults(&core), 0);
    CHECK_EQ(core.last_applied_index, 60);
    CHECK(fb.enc[0] > -3 && fb.enc[0] < 3);
}

/* A host gone in the middle of a job: WATCHDOG at watchdog_ms after its last
 * good frame (199 ms is fine, 200 latches), the job stops along its path and
 * the board holds; a frame with a bad CRC does not feed it, one out of
 * window does. */
static void test_watchdog_timing(void)
{
    uint8_t bad[6] = {0xa5, 0x00, 0x09, 0x09, 0x00, 0x00};
    uint32_t k;
    start();
    running_job();
    fb.keepalive = 0;
    send_cmd(HP_CMD_HEARTBEAT);
    EXPECT_ACK(seq - 1, HP_ACK_APPLIED);
    for (k = 1; k < 100; k++)
        fb_step(1);
    fb_feed(bad, sizeof bad); /* a bad CRC does not feed the watchdog */
    EXPECT_NAK(0, HP_NAK_CRC);
    fb_step(100);
    CHECK_EQ(hp_core_faults(&core), 0);
    CHECK(fb.motor[0] > 0 && fb.pump_on);
    fb_step(1);
    check_stops_along_the_path_and_holds(HP_FAULT_WATCHDOG);
    /* latched until CLEAR, which the frame carrying it makes possible */
    CHECK_EQ(fb_rt(HP_CMD_CLEAR), 0);
    CHECK_EQ(hp_core_faults(&core), 0);
    /* frames that are not in the window still prove the link alive */
    running_job();
    fb.keepalive = 0;
    fb_step(50);
    fb_send((uint8_t)(seq + 40), HP_CMD_HEARTBEAT, NULL, 0);
    EXPECT_NAK((uint8_t)(seq + 40), HP_NAK_OUT_OF_WINDOW);
    fb_step(199);
    CHECK_EQ(hp_core_faults(&core), 0);
    fb_step(1);
    CHECK_EQ(hp_core_faults(&core), HP_FAULT_WATCHDOG);
}

/* An idle board whose host went away is no fault: it holds its last
 * position, and a person's next command works without a CLEAR (a new
 * session: HELLO, STATUS, a move). Also after a job that ended. */
static void test_idle_board_without_a_host_is_no_fault(void)
{
    uint8_t v = HP_PROTOCOL_VERSION, p[64], len;
    reply_t r;
    start();
    fb.keepalive = 0;
    fb_step(10000);
    CHECK_EQ(hp_core_faults(&core), 0);
    CHECK(holding());
    /* the next command, a second (10 s) later */
    fb_send(50, HP_CMD_HELLO, &v, 1);
    CHECK(fb_reply(&r) && r.cmd == HP_REPLY_HELLO);
    seq = 51;
    send_cmd(HP_CMD_STATUS);
    CHECK(fb_reply(&r) && r.cmd == HP_REPLY_STATUS && hp_get_u32(r.payload + 10) == 0);
    len = setpoint_payload(p, 0, 0, 6, NULL, 0, 0, 0);
    fb_send(seq++, HP_CMD_SETPOINT, p, len);
    EXPECT_ACK(seq - 1, HP_ACK_APPLIED);
    send_cmd(HP_CMD_RUN);
    EXPECT_ACK(seq - 1, HP_ACK_APPLIED);
    /* a job that ended (ABORT), then the host goes: still no fault */
    send_cmd(HP_CMD_ABORT);
    EXPECT_ACK(seq - 1, HP_ACK_APPLIED);
    fb_step(1000);
    CHECK_EQ(hp_core_faults(&core), 0);
    CHECK(holding());
    /* but set-points queued for a job, and no host: that job stops */
    fb_send(60, HP_CMD_HELLO, &v, 1);
    fb_discard();
    seq = 61;
    len = setpoint_payload(p, 0, 0, 6, NULL, 0, 0, 0);
    fb_send(seq++, HP_CMD_SETPOINT, p, len);
    EXPECT_ACK(seq - 1, HP_ACK_APPLIED);
    fb_step(200);
    CHECK_EQ(hp_core_faults(&core), HP_FAULT_WATCHDOG);
    CHECK_EQ(hp_queue_count(&core.queue), 0);
    CHECK(holding());
}

static void test_watchdog_not_armed_before_first_frame(void)
{
    fb_reset();
    fb_step(1000);
    CHECK_EQ(hp_core_faults(&core), 0);
}

/* The e-stop input: ESTOP, de-energised (motors off, brakes on); CLEAR only
 * once the contact is closed, and then the board holds where the hose is. */
static void test_estop(void)
{
    start();
    running_job();
    fb.estop = 1;
    fb_step(1);
    CHECK_EQ(hp_core_faults(&core), HP_FAULT_ESTOP);
    CHECK(fb_deenergised());
    CHECK_EQ(hp_queue_count(&core.queue), 0);
    CHECK_EQ(fb_rt(HP_CMD_CLEAR), HP_NAK_FAULTED); /* still pressed */
    fb.estop = 0;
    fb_step(1);
    CHECK_EQ(fb_rt(HP_CMD_CLEAR), 0);
    CHECK(holding());
    /* the command latches the same fault */
    running_job();
    CHECK_EQ(fb_rt(HP_CMD_ESTOP), 0);
    CHECK_EQ(hp_core_faults(&core), HP_FAULT_ESTOP);
    CHECK(fb_deenergised());
    CHECK_EQ(fb_rt(HP_CMD_CLEAR), 0);
}

static void test_pump_logic(void)
{
    start();
    running_job();
    CHECK_EQ(fb_rt(HP_CMD_HOLD), 0); /* the hose slows to a stop: so does the concrete */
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

/* Over-pressure stops the pump and holds the hose. The reading is the median
 * of the last three samples: one sample over the limit (a noisy ADC
 * sample) is not seen, two in a row are. */
static void test_over_pressure(void)
{
    fb_reset();
    fb.loop_ua = 4000 + 15000; /* 1 mbar per uA: 15000 mbar is the limit; steady */
    fb_configure();
    next_index = 0;
    running_job();
    fb_step(200);
    CHECK_EQ(hp_core_faults(&core) & HP_FAULT_OVER_PRESSURE, 0);
    fb.loop_ua = 4000 + 15001;
    fb_step(1);
    fb.loop_ua = 4000 + 15000;
    fb_step(5);
    CHECK_EQ(hp_core_faults(&core), 0); /* one sample over: the median drops it */
    fb.loop_ua = 4000 + 15001;
    fb_step(1);
    CHECK_EQ(hp_core_faults(&core), 0);
    fb_step(1); /* the second in a row */
    check_stops_along_the_path_and_holds(HP_FAULT_OVER_PRESSURE);
    CHECK_EQ(fb_rt(HP_CMD_CLEAR), HP_NAK_FAULTED);
}

/* Over-pressure's threshold is compared in microamperes: the same as
 * comparing the millibar of every current (all 65 536 of them). */
static void test_over_pressure_threshold_exact(void)
{
    static const uint16_t fs[] = {16000, 25000, 1, 65535, 7777};
    static const uint16_t over[] = {15000, 15000, 0, 65534, 65535};
    uint32_t ua;
    int k, bad = 0;
    for (k = 0; k < 5; k++) {
        uint32_t lim = hp_pressure_over_ua(fs[k], over[k]);
        for (ua = 0; ua <= 0xFFFFu; ua++)
            if ((ua >= lim) != (hp_pressure_mbar((uint16_t)ua, fs[k]) > over[k]))
                bad++;
    }
    CHECK_EQ(bad, 0);
}

static void test_signal_loss(void)
{
    start();
    fb.loop_ua = 3600;
    fb_step(20);
    CHECK_EQ(hp_core_faults(&core), 0);
    fb.loop_ua = 0; /* one sample of nothing (a noisy ADC read): the median drops it */
    fb_step(1);
    fb.loop_ua = 3600;
    fb_step(3);
    CHECK_EQ(hp_core_faults(&core), 0);
    fb.loop_ua = 3599; /* a broken loop reads below 4 mA */
    fb_step(1);
    CHECK_EQ(hp_core_faults(&core), 0);
    fb_step(1);
    CHECK_EQ(hp_core_faults(&core), HP_FAULT_PRESSURE_SIGNAL);
    CHECK(holding());
    CHECK_EQ(fb_rt(HP_CMD_CLEAR), HP_NAK_FAULTED);
    fb.loop_ua = 4000;
    fb_step(2);
    CHECK_EQ(fb_rt(HP_CMD_CLEAR), 0);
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
    CHECK_EQ(fb_rt(HP_CMD_CLEAR), 0); /* the drop above was no fault either */
    CHECK_EQ(hp_core_faults(&core), 0);
    ramp(5200, 300);
    CHECK_EQ(hp_core_faults(&core), HP_FAULT_PRESSURE_RUNAWAY);
    CHECK(holding());
    fb_step(1); /* still rising as fast in the window: CLEAR refused */
    CHECK_EQ(fb_rt(HP_CMD_CLEAR), HP_NAK_FAULTED);
    fb_step(150); /* steady now */
    CHECK_EQ(fb_rt(HP_CMD_CLEAR), 0);
}

/* A single noisy sample where the runaway window takes its 10 ms sample: a
 * spike of 10 bar would be a rate of 100 bar/s; the median never sees it. */
static void test_noisy_sample_in_the_runaway_window(void)
{
    uint32_t k;
    start();
    fb.loop_ua = 6000;
    fb_step(300);
    for (k = 0; k < 10; k++) { /* one spike at each of the ten sample phases */
        fb_step(k + 1);
        fb.loop_ua = 16000;
        fb_step(1);
        fb.loop_ua = 6000;
    }
    fb_step(200);
    CHECK_EQ(hp_core_faults(&core), 0);
}

static void test_nothing_moves_unconfigured(void)
{
    fb_reset();
    fb.enc[0] = 123;
    fb_step(3);
    CHECK(fb_deenergised());
    CHECK_EQ(core.enc[0], 123); /* but the encoders are read, for zeroing */
}

/* An encoder that does not answer when the board is configured: nothing to
 * hold, nothing driven: ENCODER at once. */
static void test_encoder_dead_at_config(void)
{
    fb_reset();
    fb.enc_ok[1] = HP_ENC_BAD;
    fb_configure();
    CHECK_EQ(hp_core_faults(&core), HP_FAULT_ENCODER);
    CHECK(fb_deenergised());
}

/* While not running a job the loops are clamped at the hold limit; running,
 * at the output limit. */
static void test_hold_output_limit(void)
{
    test_cfg_t c = default_cfg();
    c.hold_limit = 300;
    fb_reset();
    fb_configure_with(&c);
    fb.enc[0] = -4000; /* idle, 4000 counts off its held target (0): kp 0.25 asks 1000 */
    fb_step(1);
    CHECK_EQ(fb.motor[0], 300);
    CHECK_EQ(hp_core_faults(&core), 0);
    {
        uint8_t p[64], len;
        int32_t at[6] = {-4000, 0, 0, 0, 0, 0};
        len = setpoint_payload(p, 0, 5000, 6, at, 0, 0, 0);
        fb_send(seq++, HP_CMD_SETPOINT, p, len);
        EXPECT_ACK(seq - 1, HP_ACK_APPLIED);
        len = setpoint_payload(p, 1, 6000, 6, at, 0, 0, 0);
        fb_send(seq++, HP_CMD_SETPOINT, p, len);
        EXPECT_ACK(seq - 1, HP_ACK_APPLIED);
    }
    send_cmd(HP_CMD_RUN);
    EXPECT_ACK(seq - 1, HP_ACK_APPLIED);
    fb_step(2);
    CHECK_EQ(fb.motor[0], 0);
    fb.enc[0] = -8000; /* running, 4000 counts off: the output limit (1000) */
    fb_step(1);
    CHECK_EQ(fb.motor[0], 1000);
    send_cmd(HP_CMD_ABORT);
    EXPECT_ACK(seq - 1, HP_ACK_APPLIED);
    fb_step(1);
    CHECK_EQ(fb.motor[0], 300); /* idle again: held within the hold limit */
}

/* The tension estimate: the duty that hauls a tendon in, times the tension
 * at full duty; a duty that pays out carries none; encoder_direction -1
 * turns the sign; at or over tension_limit_n the STATUS flag. */
static void test_tension_estimate(void)
{
    test_cfg_t c = default_cfg();
    reply_t r;
    c.tension_full = 10000;
    c.tension_limit = 4000;
    fb_reset();
    fb_configure_with(&c);
    /* targets at 0; encoders at +1000 and -1000: duties -250 and +250 */
    fb.enc[0] = 1000;
    fb.enc[1] = -1000;
    fb_step(1);
    CHECK_EQ(fb.motor[0], -250);
    CHECK_EQ(hp_core_tension_n(&core, 0), 2500);
    CHECK_EQ(hp_core_tension_n(&core, 1), 0);
    CHECK_EQ(hp_core_status_flags(&core) & HP_SF_TENSION, 0);
    fb.enc[0] = 1700; /* duty -425: 4250 N, over 4000 */
    fb_step(1);
    CHECK_EQ(hp_core_tension_n(&core, 0), 4250);
    CHECK(hp_core_status_flags(&core) & HP_SF_TENSION);
    send_cmd(HP_CMD_STATUS);
    CHECK(fb_reply(&r) && r.cmd == HP_REPLY_STATUS);
    CHECK_EQ(hp_get_u16(r.payload + 25 + 36), 4250);
    CHECK(r.payload[23] & HP_SF_TENSION);
    /* hauling in makes the counts grow */
    c.sflags = HP_SCFG_HAUL_UP;
    fb_reset();
    fb_configure_with(&c);
    fb.enc[1] = -1000;
    fb_step(1);
    CHECK_EQ(hp_core_tension_n(&core, 1), 2500);
}

/* The safety block is checked whole: each bad value refuses the CONFIG. */
static void test_safety_config_validation(void)
{
    uint8_t p[HP_MAX_PAYLOAD], len, v = HP_PROTOCOL_VERSION;
    test_cfg_t c;
    int k;
    fb_reset();
    fb_send(0, HP_CMD_HELLO, &v, 1);
    fb_discard();
    for (k = 0; k < 12; k++) {
        c = default_cfg();
        switch (k) {
        case 0: c.counts_per_rev = 16384; break; /* a 14-bit count on a 12-bit board */
        case 1: c.sflags = 2; break;
        case 2: c.hold_limit = 0; break;
        case 3: c.output_limit = 800; c.hold_limit = 801; break;
        case 4: c.following_counts = 0; break;
        case 5: c.stall_ms = 0; break;
        case 6: c.runaway_counts = 0; break;
        case 7: c.encoder_step = 0; break;
        case 8: c.bad_reads = 0; break;
        case 9: c.tension_full = 0; break;
        case 10: c.nm_per_count = 0; break;
        case 11: c.pump_dlpm = 0; break;
        }
        len = config_payload(p, &c);
        fb_send((uint8_t)(1 + k), HP_CMD_CONFIG, p, len);
        EXPECT_NAK((uint8_t)(1 + k), HP_NAK_BAD_PAYLOAD);
    }
    CHECK(!core.configured);
    c = default_cfg();
    len = config_payload(p, &c);
    fb_send(13, HP_CMD_CONFIG, p, len);
    EXPECT_ACK(13, HP_ACK_APPLIED);
}

/* CLEAR is refused while a fault's stop along the path is under way. */
static void test_clear_waits_for_the_stop(void)
{
    start();
    running_job();
    fb.loop_ua = 4000 + 16000;
    fb_step(2);
    CHECK(core.stopping);
    fb.loop_ua = 4000;
    fb_step(2);
    CHECK_EQ(fb_rt(HP_CMD_CLEAR), HP_NAK_FAULTED);
    fb_step(60);
    CHECK(!core.stopping);
    CHECK_EQ(fb_rt(HP_CMD_CLEAR), 0);
}

void suite_safety(void)
{
    RUN(test_travel_limit);
    RUN(test_speed_limit);
    RUN(test_time_order);
    RUN(test_measured_limit_and_clear);
    RUN(test_encoder_error);
    RUN(test_encoder_rate_limit);
    RUN(test_turn_count_mismatch);
    RUN(test_following_error);
    RUN(test_stall);
    RUN(test_stuck_encoder);
    RUN(test_runaway_inverted_motor);
    RUN(test_runaway_overload);
    RUN(test_no_false_alarm_on_a_move);
    RUN(test_watchdog_timing);
    RUN(test_idle_board_without_a_host_is_no_fault);
    RUN(test_watchdog_not_armed_before_first_frame);
    RUN(test_estop);
    RUN(test_pump_logic);
    RUN(test_pump_follows_flags);
    RUN(test_over_pressure);
    RUN(test_over_pressure_threshold_exact);
    RUN(test_signal_loss);
    RUN(test_runaway);
    RUN(test_noisy_sample_in_the_runaway_window);
    RUN(test_nothing_moves_unconfigured);
    RUN(test_encoder_dead_at_config);
    RUN(test_hold_output_limit);
    RUN(test_tension_estimate);
    RUN(test_safety_config_validation);
    RUN(test_clear_waits_for_the_stop);
}
