/* The link: bytes in (parser -> sequence window -> commands), reply frames
 * out through a ring buffer the board drains at its own pace. */
#include <string.h>

#include "core_internal.h"
#include "crc.h"

void hp_core_init(hp_core_t *c, const hp_hal_t *hal)
{
    memset(c, 0, sizeof(*c));
    c->hal = hal;
    hp_parser_init(&c->parser);
    hp_queue_clear(&c->queue);
    hp_pressure_reset(&c->pressure);
    hp_platform_reset(&c->plat);
    c->mode = HP_MODE_IDLE;
    c->last_applied_index = HP_LAST_INDEX_NONE;
    hpi_clock_reset(c);
    hpi_outputs_off(c);
}

uint16_t hpi_watchdog_ms(const hp_core_t *c)
{
    return c->configured ? c->cfg.watchdog_ms : HP_DEFAULT_WATCHDOG_MS;
}

static void tx_put(hp_core_t *c, uint8_t b)
{
    c->tx[(c->tx_head + c->tx_count) % HP_TX_BUFFER] = b;
    c->tx_count++;
}

void hpi_send(hp_core_t *c, uint8_t cmd, const uint8_t *payload, uint8_t len)
{
    uint8_t seq = c->board_seq++; /* counted even if dropped: the host sees the gap */
    uint16_t crc = HP_CRC16_INIT;
    uint8_t i;
    if ((uint32_t)c->tx_count + len + HP_FRAME_OVERHEAD > HP_TX_BUFFER) {
        c->tx_dropped++; /* never a partial frame on the wire */
        return;
    }
    tx_put(c, HP_SYNC);
    tx_put(c, len);
    crc = hp_crc16_update(crc, len);
    tx_put(c, seq);
    crc = hp_crc16_update(crc, seq);
    tx_put(c, cmd);
    crc = hp_crc16_update(crc, cmd);
    for (i = 0; i < len; i++) {
        tx_put(c, payload[i]);
        crc = hp_crc16_update(crc, payload[i]);
    }
    tx_put(c, (uint8_t)(crc & 0xFFu));
    tx_put(c, (uint8_t)(crc >> 8));
}

static void remember(hp_core_t *c, uint8_t seq, uint8_t reply, uint8_t code)
{
    uint8_t k = (uint8_t)(seq % HP_WINDOW);
    if (!c->rec || seq != c->rec_seq)
        return;
    c->ans_seq[k] = seq;
    c->ans_cmd[k] = c->rec_cmd;
    c->ans_reply[k] = reply;
    c->ans_code[k] = code;
    c->ans_valid |= (uint16_t)(1u << k);
}

void hpi_ack(hp_core_t *c, uint8_t seq, uint8_t code)
{
    uint8_t p[2];
    p[0] = seq;
    p[1] = code;
    remember(c, seq, HP_REPLY_ACK, code);
    hpi_send(c, HP_REPLY_ACK, p, 2);
}

void hpi_nak(hp_core_t *c, uint8_t seq, uint8_t reason)
{
    uint8_t p[2];
    p[0] = seq;
    p[1] = reason;
    remember(c, seq, HP_REPLY_NAK, reason);
    hpi_send(c, HP_REPLY_NAK, p, 2);
}

int hpi_answer_again(hp_core_t *c, uint8_t seq, uint8_t cmd)
{
    uint8_t k = (uint8_t)(seq % HP_WINDOW);
    if (!((c->ans_valid >> k) & 1u) || c->ans_seq[k] != seq || c->ans_cmd[k] != cmd)
        return 0;
    if (c->ans_reply[k] == HP_REPLY_ACK)
        hpi_ack(c, seq, c->ans_code[k]);
    else
        hpi_nak(c, seq, c->ans_code[k]);
    return 1;
}

int hp_core_tx_pop(hp_core_t *c, uint8_t *byte)
{
    if (!c->tx_count)
        return 0;
    *byte = c->tx[c->tx_head];
    c->tx_head = (uint16_t)((c->tx_head + 1u) % HP_TX_BUFFER);
    c->tx_count--;
    return 1;
}

void hp_core_poll(hp_core_t *c)
{
    while (c->tx_count) {
        if (!c->hal->uart_tx_byte(c->hal->ctx, c->tx[c->tx_head]))
            return; /* UART busy: keep the byte for the next poll */
        c->tx_head = (uint16_t)((c->tx_head + 1u) % HP_TX_BUFFER);
        c->tx_count--;
    }
}

static void on_frame(hp_core_t *c, const hp_frame_t *f)
{
    int check = hpi_check_frame(c, f);
    uint8_t d;

    /* Any frame with a good CRC proves the link alive. */
    c->wd_armed = 1;
    c->wd_last_ms = c->hal->millis(c->hal->ctx);

    /* A frame the board cannot read is dropped before the window check, so it
     * consumes no sequence number (docs/protocol.md, "Sequence numbers"). */
    if (check == -1) {
        c->unknown_commands++;
        hpi_nak(c, f->seq, HP_NAK_UNKNOWN_COMMAND);
        return;
    }
    if (check == -2) { /* a reason of its own: BAD_PAYLOAD uses the SEQ */
        c->bad_payloads++;
        hpi_nak(c, f->seq, HP_NAK_PAYLOAD_LENGTH);
        return;
    }
    if (f->cmd == HP_CMD_HELLO) {
        c->expected = (uint8_t)(f->seq + 1u);
        c->ans_valid = 0; /* a new session: no answer of the old one is repeated */
        hpi_execute(c, f, 0);
        return;
    }
    d = (uint8_t)(f->seq - c->expected);
    if (d == 0) {
        c->expected++;
        c->rec = 1;
        c->rec_seq = f->seq;
        c->rec_cmd = f->cmd;
        hpi_execute(c, f, 0);
        c->rec = 0;
    } else if (d >= 256u - HP_WINDOW) {
        c->duplicates++;
        hpi_execute(c, f, 1);
    } else {
        c->out_of_window++;
        hpi_nak(c, f->seq, HP_NAK_OUT_OF_WINDOW);
    }
}

static void on_event(void *ctx, hp_event_t ev, const hp_frame_t *f)
{
    hp_core_t *c = (hp_core_t *)ctx;
    /* The SEQ of a frame that failed its checks cannot be trusted: 0. */
    if (ev == HP_EV_CRC_ERROR)
        hpi_nak(c, 0, HP_NAK_CRC);
    else if (ev == HP_EV_LENGTH_ERROR)
        hpi_nak(c, 0, HP_NAK_LENGTH);
    else
        on_frame(c, f);
}

void hp_core_rx_byte(hp_core_t *c, uint8_t byte)
{
    hp_parser_feed(&c->parser, byte, on_event, c);
}

uint16_t hp_core_control_hz(const hp_core_t *c)
{
    return c->configured ? c->cfg.control_hz : 1000u;
}

uint8_t hp_core_state(const hp_core_t *c)
{
    return c->faults ? HP_STATE_FAULTED : c->mode;
}

uint32_t hp_core_faults(const hp_core_t *c)
{
    return c->faults;
}

uint32_t hp_core_last_applied_index(const hp_core_t *c)
{
    return c->last_applied_index;
}

void hp_core_stats(const hp_core_t *c, hp_stats_t *out)
{
    out->frames_ok = c->parser.frames_ok;
    out->crc_errors = c->parser.crc_errors;
    out->length_errors = c->parser.length_errors;
    out->unknown_commands = c->unknown_commands;
    out->bad_payloads = c->bad_payloads;
    out->out_of_window = c->out_of_window;
    out->duplicates = c->duplicates;
    out->tx_dropped = c->tx_dropped;
}

uint32_t hp_core_job_ms(const hp_core_t *c)
{
    return c->job_ms;
}

int32_t hp_core_platform_steps(const hp_core_t *c)
{
    return hpi_has_platform(c) ? c->plat.pos : 0;
}

uint8_t hp_core_platform_flags(const hp_core_t *c)
{
    if (!hpi_has_platform(c))
        return 0;
    return (uint8_t)((c->plat.homed ? HP_PLAT_HOMED : 0u) |
                     (c->plat.phase != HP_HOME_NONE ? HP_PLAT_HOMING : 0u) |
                     (c->plat.sw ? HP_PLAT_SWITCH : 0u) | (c->plat.v ? HP_PLAT_MOVING : 0u));
}

size_t hp_core_sizeof(void)
{
    return sizeof(hp_core_t);
}
