/* Shared between the core's own files (link.c, commands.c, control.c); not
 * part of the board's interface. */
#ifndef HP_CORE_INTERNAL_H
#define HP_CORE_INTERNAL_H

#include "hp_core.h"

/* link.c: queue one reply frame (dropped whole if the tx buffer is full). */
void hpi_send(hp_core_t *c, uint8_t cmd, const uint8_t *payload, uint8_t len);
void hpi_ack(hp_core_t *c, uint8_t seq, uint8_t code);
void hpi_nak(hp_core_t *c, uint8_t seq, uint8_t reason);
/* A duplicate of command `cmd` with SEQ `seq`: send the ACK/NAK it got the first time
 * (1), or 0 when that answer is not remembered (not in the last HP_WINDOW, or no ACK/NAK). */
int hpi_answer_again(hp_core_t *c, uint8_t seq, uint8_t cmd);
uint16_t hpi_watchdog_ms(const hp_core_t *c);

/* commands.c */
/* 0: the payload length fits the command; -1 unknown command; -2 bad length. */
int hpi_check_frame(const hp_core_t *c, const hp_frame_t *f);
/* Carry out a frame that passed the window check; duplicate = 1 for a
 * resend of one of the last 16. */
void hpi_execute(hp_core_t *c, const hp_frame_t *f, int duplicate);

/* control.c */
uint8_t hpi_n(const hp_core_t *c); /* channels in use: configured n, else the board's */
/* Latch fault bits: the job ends, motors, pump and vibrators off at once. */
void hpi_latch_fault(hp_core_t *c, uint32_t bits);
/* End the job: queue emptied, state idle, outputs off. */
void hpi_end_job(hp_core_t *c);
/* Fault conditions present right now (what CLEAR must not clear). */
uint32_t hpi_conditions(hp_core_t *c);
void hpi_outputs_off(hp_core_t *c);
/* 1 when the configuration has the platform axis. */
int hpi_has_platform(const hp_core_t *c);
/* Set-point channel i: tendon i (< n_tendons), the platform at n_tendons. */
int32_t hpi_sp_value(const hp_core_t *c, const hp_setpoint_t *sp, uint8_t i);

/* clock.c: the job clock's rate (HOLD slows it to a stop, RUN speeds it up) */
void hpi_clock_reset(hp_core_t *c);
void hpi_clock_hold(hp_core_t *c);
void hpi_clock_run(hp_core_t *c);
uint32_t hpi_clock_advance(hp_core_t *c, uint32_t dt); /* job ms for dt board ms */
uint16_t hpi_clock_scale(const hp_core_t *c, uint16_t permille);

#endif
