/* The ATmega2560 board layer: implements firmware/core/hal.h on the Arduino
 * Mega 2560 and runs the core's main loop. Pins: pins.h (= docs/hardware.md).
 * No heap; every buffer is static. 16 MHz crystal assumed (F_CPU).
 *
 * Timer0  CTC 1 kHz: millis (compare A) and the control step (compare B, a
 *         nested interrupt: the step runs ahead of the byte handling it
 *         interrupts, which the core locks out only around what a frame does
 *         to its state; hal.h, lock)
 * Timer1  CTC, 2 MHz: the platform stepper's pulses (compare A raises STEP,
 *         compare B lowers it a pulse width after the rise), a batch per control step
 * Timer3  free-running at clk/1: the encoders' select-to-clock wait
 * Timer2  fast PWM on OC2B: pump speed (RC-filtered, amplified to 0-10 V)
 * Timer4/5 phase-correct PWM, TOP 400 (20 kHz): the six H-bridge PWM inputs
 * UART0   250 000 baud 8N1 (U2X, UBRR 7: exact); RX interrupt into a 1024-byte
 *         ring, TX from a 128-byte ring drained by the UDRE interrupt and filled
 *         by hp_core_poll through uart_tx_bytes; the main loop parses the
 *         received bytes and answers, in the time the control steps leave
 * SPI     master, mode 0, 2 MHz: AMT22-class encoders, one chip select each
 * ADC     A0, AVcc reference, one conversion started per control step
 * WDT     30 ms, reset after each control step: a step that hangs (an SPI
 *         busy-wait) or stops coming resets the board, whose pins then float:
 *         the pull-downs stop the motors, the pump and the vibrators and
 *         engage the brakes (docs/hardware.md, "Safety chain"). A main loop
 *         that stops serving the link is the core's watchdog's (no frame for
 *         watchdog_ms: WATCHDOG, the hose held) */
#ifndef F_CPU
#define F_CPU 16000000UL
#endif

#include <avr/interrupt.h>
#include <avr/io.h>
#include <avr/wdt.h>
#include <stdint.h>

#include "hp_core.h"
#include "pins.h"


/* AMT22 resolution: 12 (position in bits 13..2 of the word) or 14 bits. */
#ifndef HP_ENC_BITS
#define HP_ENC_BITS 12
#endif
/* The 14-bit signed turn counter is offset by 2^13 so that the encoder's own
 * zero (turn 0, position 0) is the middle of [0, 2^(HP_ENC_BITS+14)), where an
 * unzeroed robot file puts the straight hose (docs/hardware.md). */
#define ENC_TURN_OFFSET 8192L

/* -- reset cause and the watchdog ------------------------------------------- */
/* MCUSR as the reset left it (PORF, EXTRF, BORF, WDRF, JTRF: HP_RESET_*),
 * read before anything else runs. After a watchdog reset the WDT stays on at
 * its shortest period: it is cleared and turned off here, in .init3 (before
 * the C start-up clears .bss), as the datasheet asks, and main() turns it on
 * again once the board is set up. */
static uint8_t reset_cause __attribute__((section(".noinit")));

void board_early_reset_cause(void) __attribute__((naked, used, section(".init3")));
void board_early_reset_cause(void)
{
    reset_cause = MCUSR;
    MCUSR = 0;
    wdt_disable();
}

/* -- clock ---------------------------------------------------------------- */
static volatile uint32_t ms_clock;
static volatile uint32_t us_base; /* 1000 ms_clock, kept by the tick: micros without a product */

ISR(TIMER0_COMPA_vect)
{
    /* the flag is cleared by the interrupt's entry on the ATmega, not in
     * simavr: hal_micros reads it as a tick not yet counted */
    TIFR0 = (uint8_t)(1u << OCF0A);
    ms_clock++;
    us_base += 1000u;
}

static uint32_t hal_millis(void *ctx)
{
    uint32_t t;
    uint8_t s = SREG;
    (void)ctx;
    cli();
    t = ms_clock;
    SREG = s;
    return t;
}

/* Microseconds: the ms count and timer 0 (4 us a count at clk/64); a compare
 * match whose interrupt has not run yet (the count has wrapped to a small
 * value) is the next ms. The control step's own timing (STATS). */
static uint32_t hal_micros(void *ctx)
{
    uint32_t m;
    uint8_t t, s = SREG;
    (void)ctx;
    cli();
    m = us_base;
    t = TCNT0;
    if ((TIFR0 & (1u << OCF0A)) && t < 125u)
        m += 1000u;
    SREG = s;
    return m + (uint16_t)((uint16_t)t << 2);
}

/* -- UART0 ---------------------------------------------------------------- */
/* The receive ring holds more than the host's window: 16 frames unacknowledged
 * (16 platform SETPOINTs are 720 bytes) and its 206-byte flush. The bytes of a
 * go-back-N resend arrive at the line's rate while the board parses them between
 * control steps: the ring takes the burst, and no byte is lost to a full ring. */
#define RX_RING 1024u
#define RX_RUN 16u /* bytes handed to the core at a time: the tick is checked between runs */
static volatile uint8_t rx_ring[RX_RING];
static volatile uint16_t rx_head, rx_tail; /* masked with RX_RING - 1 */
static volatile uint8_t rx_overruns;
static volatile uint8_t tx_ring[128];
static volatile uint8_t tx_head, tx_tail; /* masked with 127 */

/* Every received byte pays this at the line's rate: a go-back-N resend comes
 * at 22 700 bytes/s (simavr's 11-bit bytes; 25 000 on the wire) while the
 * control step runs, and the step is late by what the interrupts take. By
 * hand it is 71 cycles with the entry and the reti, where gcc's took 99 (no
 * r0, r1 or RAMPZ, six bytes saved instead of thirteen): 640 cycles a
 * millisecond at the line's rate. It does
 *     b = UDR0; next = (rx_head + 1) & (RX_RING - 1);
 *     if (next == rx_tail) rx_overruns++; else { rx_ring[rx_head] = b; rx_head = next; }
 * (UDR0 read on both paths: the read clears the receive flag). */
ISR(USART0_RX_vect, ISR_NAKED)
{
    __asm__ volatile(
        "push r24\n\t"
        "in r24, __SREG__\n\t"
        "push r24\n\t"
        "push r25\n\t"
        "push r23\n\t"
        "push r22\n\t"
        "push r30\n\t"
        "push r31\n\t"
        "lds r23, %[udr]\n\t"
        "lds r30, %[head]\n\t"
        "lds r31, %[head]+1\n\t"
        "movw r24, r30\n\t"
        "adiw r24, 1\n\t"
        "andi r25, %[mask_hi]\n\t"
        "lds r22, %[tail]\n\t"
        "cp r24, r22\n\t"
        "lds r22, %[tail]+1\n\t"
        "cpc r25, r22\n\t"
        "breq 1f\n\t"
        "subi r30, lo8(-(%[ring]))\n\t"
        "sbci r31, hi8(-(%[ring]))\n\t"
        "st Z, r23\n\t"
        "sts %[head]+1, r25\n\t"
        "sts %[head], r24\n\t"
        "rjmp 2f\n\t"
        "1:\n\t"
        "lds r24, %[ovr]\n\t"
        "subi r24, 0xFF\n\t"
        "sts %[ovr], r24\n\t"
        "2:\n\t"
        "pop r31\n\t"
        "pop r30\n\t"
        "pop r22\n\t"
        "pop r23\n\t"
        "pop r25\n\t"
        "pop r24\n\t"
        "out __SREG__, r24\n\t"
        "pop r24\n\t"
        "reti\n\t"
        :
        : [udr] "n"(_SFR_MEM_ADDR(UDR0)), [head] "i"(&rx_head), [tail] "i"(&rx_tail),
          [ring] "i"(rx_ring), [ovr] "i"(&rx_overruns), [mask_hi] "M"((RX_RING - 1u) >> 8));
}

/* Every byte sent pays this (a STATUS_REPLY, the answers of a resent window):
 * by hand, 56 cycles where gcc's took 78. It does
 *     if (tx_head == tx_tail) UCSR0B &= ~(1 << UDRIE0);
 *     else { UDR0 = tx_ring[tx_tail]; tx_tail = (tx_tail + 1) & 127; } */
ISR(USART0_UDRE_vect, ISR_NAKED)
{
    __asm__ volatile(
        "push r24\n\t"
        "in r24, __SREG__\n\t"
        "push r24\n\t"
        "push r25\n\t"
        "push r30\n\t"
        "push r31\n\t"
        "lds r30, %[tail]\n\t"
        "lds r25, %[head]\n\t"
        "cp r30, r25\n\t"
        "breq 1f\n\t"
        "ldi r31, 0\n\t"
        "subi r30, lo8(-(%[ring]))\n\t"
        "sbci r31, hi8(-(%[ring]))\n\t"
        "ld r24, Z\n\t"
        "sts %[udr], r24\n\t"
        "lds r24, %[tail]\n\t"
        "subi r24, 0xFF\n\t"
        "andi r24, 0x7F\n\t"
        "sts %[tail], r24\n\t"
        "rjmp 2f\n\t"
        "1:\n\t"
        "lds r24, %[ucsrb]\n\t"
        "andi r24, %[no_udrie]\n\t"
        "sts %[ucsrb], r24\n\t"
        "2:\n\t"
        "pop r31\n\t"
        "pop r30\n\t"
        "pop r25\n\t"
        "pop r24\n\t"
        "out __SREG__, r24\n\t"
        "pop r24\n\t"
        "reti\n\t"
        :
        : [udr] "n"(_SFR_MEM_ADDR(UDR0)), [ucsrb] "n"(_SFR_MEM_ADDR(UCSR0B)),
          [no_udrie] "M"(0xFFu & ~(1u << UDRIE0)), [head] "i"(&tx_head), [tail] "i"(&tx_tail),
          [ring] "i"(tx_ring));
}

static uint8_t hal_uart_tx_byte(void *ctx, uint8_t b)
{
    uint8_t next = (uint8_t)((tx_head + 1u) & 127u);
    (void)ctx;
    if (next == tx_tail)
        return 0;
    tx_ring[tx_head] = b;
    tx_head = next;
    UCSR0B |= (uint8_t)(1u << UDRIE0);
    return 1;
}

/* A run of reply bytes into the ring (hp_core_poll): one loop and one
 * interrupt enable for the run, not a call per byte. Returns how many fit. */
static uint8_t hal_uart_tx_bytes(void *ctx, const uint8_t *b, uint8_t n)
{
    uint8_t head = tx_head, tail = tx_tail, k = 0;
    (void)ctx;
    while (k < n) {
        uint8_t next = (uint8_t)((head + 1u) & 127u);
        if (next == tail)
            break;
        tx_ring[head] = b[k++];
        head = next;
    }
    tx_head = head;
    if (k)
        UCSR0B |= (uint8_t)(1u << UDRIE0);
    return k;
}

/* 1 << i for a channel (the AVR shifts by a variable one bit at a time) */
static const uint8_t enc_bit[HP_BOARD_CHANNELS] = {1u, 2u, 4u, 8u, 16u, 32u};

/* -- motors --------------------------------------------------------------- */
static void hal_write_motors(void *ctx, const int16_t *permille, uint8_t n)
{
    static volatile uint16_t *const ocr[HP_BOARD_CHANNELS] = {&OCR4A, &OCR4B, &OCR4C,
                                                             &OCR5A, &OCR5B, &OCR5C};
    uint8_t dir = 0, i;
    (void)ctx;
    for (i = 0; i < HP_BOARD_CHANNELS; i++) {
        int16_t p = i < n ? permille[i] : 0;
        uint16_t mag;
        if (p < 0) {
            mag = (uint16_t)(-p);
        } else {
            mag = (uint16_t)p;
            if (p > 0)
                dir |= enc_bit[i]; /* the direction pins are bits 0-5 too */
        }
        if (mag > 1000u)
            mag = 1000u;
        /* mag * 400 / 1000 = 2 mag / 5, exactly, without a division:
         * 13108 / 65536 exceeds 1/5 by 1.2e-5, at most 0.024 on 2 mag <= 2000,
         * less than the 0.2 gap to the next integer */
        *ocr[i] = (uint16_t)(((uint32_t)(uint16_t)(2u * mag) * 13108u) >> 16);
    }
    DIR_PORT = (uint8_t)((DIR_PORT & (uint8_t)~DIR_MASK) | dir);
}

/* -- pump and vibrators ---------------------------------------------------- */
static void hal_write_pump(void *ctx, uint8_t enable, uint16_t permille)
{
    static uint16_t last_permille = 0xFFFFu;
    static uint8_t last_ocr;
    (void)ctx;
    if (permille > 1000u)
        permille = 1000u;
    if (permille != last_permille) { /* one division when the speed changes */
        last_permille = permille;
        last_ocr = (uint8_t)((uint32_t)permille * 255u / 1000u);
    }
    OCR2B = enable ? last_ocr : 0u;
    if (enable)
        PUMP_EN_PORT |= (uint8_t)(1u << PUMP_EN_BIT);
    else
        PUMP_EN_PORT &= (uint8_t)~(1u << PUMP_EN_BIT);
}

static void hal_write_vibrators(void *ctx, uint8_t mask)
{
    uint8_t v = VIB_PORT & (uint8_t)~((1u << VIB1_BIT) | (1u << VIB2_BIT));
    (void)ctx;
    if (mask & 1u)
        v |= (uint8_t)(1u << VIB1_BIT);
    if (mask & 2u)
        v |= (uint8_t)(1u << VIB2_BIT);
    VIB_PORT = v;
}

/* -- brakes ----------------------------------------------------------------- */
static void hal_write_brake(void *ctx, uint8_t engaged)
{
    (void)ctx;
    if (engaged)
        BRAKE_PORT &= (uint8_t)~(1u << BRAKE_BIT);
    else
        BRAKE_PORT |= (uint8_t)(1u << BRAKE_BIT);
}

/* -- e-stop ----------------------------------------------------------------- */
/* NC contact to ground, pull-up: low = closed = not pressed; a press or a
 * broken wire opens the contact and the pull-up reads high = active. The
 * contact's second pole cuts the motors, the pump, the vibrators and the
 * brakes' release in hardware (docs/hardware.md, "Safety chain"); this input
 * is the firmware's view of it, debounced over three control steps (3 ms: a
 * bouncing contact or a spike changes the state once, or not at all). The
 * first read is taken as it is. */
static uint8_t hal_read_estop(void *ctx)
{
    static uint8_t history, state, started;
    uint8_t pin = (ESTOP_PIN >> ESTOP_BIT) & 1u;
    (void)ctx;
    if (!started) {
        started = 1;
        state = pin;
        history = pin ? 7u : 0u;
        return state;
    }
    history = (uint8_t)(((history << 1) | pin) & 7u);
    if (history == 7u)
        state = 1;
    else if (history == 0u)
        state = 0;
    return state;
}

/* -- pressure loop ------------------------------------------------------------ */
static uint16_t loop_ua;

static uint16_t hal_read_loop_current_ua(void *ctx)
{
    (void)ctx;
    /* Conversions take 13 ADC clocks at 125 kHz = 104 us, well inside 1 ms: the
     * result of the conversion started one call ago is read, the next started.
     * I = V / 250 ohm, V = ADC * 5000 mV / 1024, so
     * I[uA] = ADC * 5000 / 1024 / 250 * 1000 = ADC * 625 / 32 (19.53 uA a step;
     * 4 mA reads 204-205, 20 mA 1023 = 19 980 uA: the top of the range is the rail). */
    if (!(ADCSRA & (1u << ADSC))) {
        uint16_t adc = ADC;
        loop_ua = (uint16_t)(((uint32_t)adc * 625u) >> 5);
        ADCSRA |= (uint8_t)(1u << ADSC);
    }
    return loop_ua;
}

/* -- encoders ------------------------------------------------------------- */
/* A 4-byte AMT22 read (position + turns) costs about 560 cycles at 2 MHz SCK,
 * six of them 3 400: with the core's 12 900 that is over the 16 000 of a
 * millisecond. So each step reads the 2-byte position of five encoders and
 * counts their turns from the wrap of the position (at most 3.6 counts a
 * millisecond at full speed against a wrap of 4096: unambiguous), and reads one
 * encoder in full (round robin), which resets its turn count to the
 * encoder's own: every encoder is re-read absolutely every 6 ms. A channel
 * whose last read failed is read in full next time. */
static int16_t enc_turns[HP_BOARD_CHANNELS];
static uint16_t enc_pos[HP_BOARD_CHANNELS];
static uint8_t enc_valid; /* bit i: enc_turns[i] / enc_pos[i] are known */
static uint8_t enc_again; /* bit i: read channel i in full next (its turns disagreed) */
static uint8_t enc_rr;    /* the channel read in full on this step */

#define ENC_REV (1u << HP_ENC_BITS)
/* A position more than this from the last read of its channel (1 ms before,
 * 3.6 counts at full speed) is a bad word, not a move: it would spoil the
 * turn count from the wraps. The channel is read in full next time. */
#define ENC_JUMP_MAX 64

/* AMT22 check bits: K1 (bit 15) makes bits 15,13,..,1 odd, K0 (bit 14) bits
 * 14,12,..,0. Returns 1 if the word is consistent. One fold of the two bytes
 * and two of the halves leave the odd bits' parity in bit 1 and the even
 * bits' in bit 0 (folds by even distances keep the classes apart): ~12
 * cycles, no variable shift (the AVR has no barrel shifter). */
static uint8_t amt_check(uint16_t w)
{
    uint8_t x = (uint8_t)((uint8_t)w ^ (uint8_t)(w >> 8));
    x ^= (uint8_t)(x >> 4);
    x ^= (uint8_t)(x >> 2);
    return (uint8_t)((x & 3u) == 3u);
}

/* Timer 3 runs free at clk/1 (no interrupt, no pin): the bus's waits are
 * measured on it, never shorter than the AMT22 needs, and spent on the last
 * channel's count where they can be: 2.5 us from the select to the first
 * clock, and a byte (8 SCK at 2 MHz: 4 us) and the AMT22's 3 us between bytes
 * from one byte's start to the next's (the byte is in SPDR by then), the last
 * of which also keeps the 3 us from the last clock to the release. */
#define CS_TO_CLOCK_CYCLES 40u
#define BYTE_AND_GAP_CYCLES 112u

static inline void wait_since(uint16_t t, uint16_t cycles)
{
    while ((uint16_t)(TCNT3 - t) < cycles)
        ;
}

/* The next byte out, a byte and a gap after the last one began at *t */
static inline uint8_t spi_next(uint16_t *t, uint8_t out)
{
    uint8_t in;
    wait_since(*t, BYTE_AND_GAP_CYCLES);
    in = SPDR;
    SPDR = out;
    *t = TCNT3;
    return in;
}

/* Channel i's count from its words, and what the read was (HP_ENC_*): BAD if
 * a check bit is wrong (a missing encoder reads 0xFFFF, MISO pulled up: it
 * fails them) or the position jumped; TURNS for a full read whose turn count
 * is not the one counted from the wraps (the counted one is kept, and the
 * channel read in full again: the core latches TURNS on two in a row). */
static void amt_count(uint8_t i, uint8_t full, uint16_t w, uint16_t tw, int32_t *counts,
                      uint8_t *ok)
{
    uint16_t p;
    uint8_t bit = enc_bit[i], code = full ? HP_ENC_FULL : HP_ENC_OK;
    if (!amt_check(w) || (full && !amt_check(tw))) {
        ok[i] = HP_ENC_BAD;
        enc_valid &= (uint8_t)~bit;
        return;
    }
    p = (uint16_t)(w & 0x3FFFu) >> (14 - HP_ENC_BITS);
    if (enc_valid & bit) {
        int16_t d = (int16_t)(p - enc_pos[i]);
        int16_t t = enc_turns[i];
        if (d > (int16_t)(ENC_REV / 2u)) {
            t--; /* wrapped backwards through 0 */
            d = (int16_t)(d - (int16_t)ENC_REV);
        } else if (d < -(int16_t)(ENC_REV / 2u)) {
            t++;
            d = (int16_t)(d + (int16_t)ENC_REV);
        }
        if (d > ENC_JUMP_MAX || d < -ENC_JUMP_MAX) {
            ok[i] = HP_ENC_BAD; /* and anchored afresh by the next, full, read */
            enc_valid &= (uint8_t)~bit;
            return;
        }
        enc_turns[i] = t;
        enc_again &= (uint8_t)~bit;
        if (full && (int16_t)(tw << 2) >> 2 != t) { /* 14-bit two's complement */
            code = HP_ENC_TURNS;
            enc_again |= bit;
        }
    } else {
        /* not known (boot, a failed read): a full read says where it is */
        if (!full) {
            ok[i] = HP_ENC_BAD;
            return;
        }
        enc_turns[i] = (int16_t)(tw << 2) >> 2;
    }
    enc_pos[i] = p;
    enc_valid |= bit;
    {
        /* (turns + 8192) 2^HP_ENC_BITS + p from its 16-bit halves (register
         * moves, not a 32-bit product); the high half sign-extended (gcc
         * shifts a negative int16 arithmetically), so a count below the
         * encoder's range stays negative as the product was */
        int16_t t = (int16_t)(enc_turns[i] + (int16_t)ENC_TURN_OFFSET);
        uint16_t hi = (uint16_t)(int16_t)(t >> (16 - HP_ENC_BITS));
        uint16_t lo = (uint16_t)((uint16_t)((uint16_t)t << HP_ENC_BITS) | p);
        counts[i] = (int32_t)(((uint32_t)hi << 16) | lo);
    }
    ok[i] = code;
}

/* Each step: the six encoders, one after another; channel i - 1's words are
 * counted while channel i's first byte shifts (the CPU's work inside the bus's
 * waits). A full read is 0x00 0xA0 0x00 0x00 (position, turns), a position read
 * 0x00 0x00. The last byte of each channel waits for SPIF too: a bus that
 * never completes a byte hangs here, and the watchdog resets the board. */
static void hal_read_encoders(void *ctx, int32_t *counts, uint8_t *ok, uint8_t n)
{
    uint8_t i, m = n < HP_BOARD_CHANNELS ? n : HP_BOARD_CHANNELS;
    uint8_t full = 0, last_full = 0;
    uint16_t w = 0, tw = 0, lw = 0, ltw = 0, t = 0;
    (void)ctx;
    for (i = 0; i <= m; i++) { /* one call site each: gcc inlines amt_count */
        uint8_t bit = i < m ? enc_bit[i] : 0u;
        if (i < m) {
            full = (uint8_t)(i == enc_rr || !(enc_valid & bit) || (enc_again & bit));
            ENC_CS_PORT &= (uint8_t)~bit;
            t = TCNT3;
            wait_since(t, CS_TO_CLOCK_CYCLES);
            SPDR = 0x00;
            t = TCNT3;
        }
        if (i) /* the last channel's count while this byte shifts */
            amt_count((uint8_t)(i - 1u), last_full, lw, ltw, counts, ok);
        if (i == m)
            break;
        w = (uint16_t)spi_next(&t, full ? 0xA0 : 0x00) << 8;
        tw = 0;
        if (full) {
            w |= spi_next(&t, 0x00);
            tw = (uint16_t)spi_next(&t, 0x00) << 8;
        }
        wait_since(t, BYTE_AND_GAP_CYCLES);
        while (!(SPSR & (1u << SPIF)))
            ;
        if (full)
            tw |= SPDR;
        else
            w |= SPDR;
        ENC_CS_PORT |= bit;
        lw = w;
        ltw = tw;
        last_full = full;
    }
    for (i = m; i < n; i++) {
        counts[i] = 0;
        ok[i] = HP_ENC_BAD;
    }
    enc_rr = (uint8_t)(enc_rr + 1u >= HP_BOARD_CHANNELS ? 0u : enc_rr + 1u);
}

/* -- platform stepper ------------------------------------------------------------ */
/* The core hands over the steps of each millisecond; timer 1 (prescaler 8:
 * 2 MHz) spreads them evenly over it: compare A (TOP, every period) raises
 * STEP and counts the pulse, compare B (pulse_us after the rise) lowers it, and the
 * timer stops after the last one. Steps not yet emitted when the next batch
 * comes are carried into it, signed, so that the count stays exact. */
static volatile uint16_t step_left; /* pulses still to start */
static volatile uint8_t step_up;    /* the direction of step_left: 1 = positive */
static volatile uint8_t step_width; /* timer-1 ticks (0.5 us) of a pulse */

#define T1_RUN ((1u << WGM12) | (1u << CS11)) /* CTC on OCR1A, clk / 8 */
#define T1_STOP (1u << WGM12)

ISR(TIMER1_COMPA_vect)
{
    if (step_left) {
        STEP_PORT |= (uint8_t)(1u << STEP_BIT);
        step_left--;
        /* the pulse ends step_width after it really began, whatever this
         * interrupt's latency (another interrupt, a cli section): a compare B
         * at a fixed count would shorten it by that much */
        OCR1B = (uint16_t)(TCNT1 + step_width);
        TIFR1 = (uint8_t)(1u << OCF1B); /* a match of the old OCR1B is stale */
    } else {
        TCCR1B = T1_STOP; /* a period after the last pulse, which has ended */
    }
}

/* the falling edge only: one instruction that touches neither a register nor
 * SREG (cbi), so no prologue: 13 cycles with the vector's jump and reti
 * instead of 22 (ISR_NAKED) */
ISR(TIMER1_COMPB_vect, ISR_NAKED)
{
    STEP_PORT &= (uint8_t)~(1u << STEP_BIT);
    reti();
}

static void hal_platform_steps(void *ctx, int16_t steps, uint8_t pulse_us)
{
    int16_t total;
    uint16_t mag, top;
    uint8_t s = SREG;
    (void)ctx;
    cli();
    total = (int16_t)((step_up ? (int16_t)step_left : -(int16_t)step_left) + steps);
    if (total == 0) {
        step_left = 0; /* compare A stops the timer a period after the last pulse */
        SREG = s;
        return;
    }
    mag = (uint16_t)(total < 0 ? -total : total);
    /* DIR changes at least one period (>= 100 us) before the next rising edge */
    if ((total > 0) != (step_up != 0)) {
        step_up = total > 0;
        if (step_up)
            STEP_PORT |= (uint8_t)(1u << PDIR_BIT);
        else
            STEP_PORT &= (uint8_t)~(1u << PDIR_BIT);
    }
    step_left = mag;
    /* 2000 / mag, from a table for the usual batch (no division in the step) */
    {
        static const uint16_t per[21] = {0,   2000, 1000, 666, 500, 400, 333, 285, 250, 222, 200,
                                         181, 166,  153,  142, 133, 125, 117, 111, 105, 100};
        top = mag <= 20u ? per[mag] : (uint16_t)(2000u / mag);
    }
    if (top < 4u * pulse_us + 2u)
        top = (uint16_t)(4u * pulse_us + 2u); /* a late batch: the rest goes next ms */
    step_width = (uint8_t)(2u * pulse_us); /* pulse_us <= 100 (CONFIG) */
    if (TCNT1 >= top - 1u)
        TCNT1 = (uint16_t)(top - 2u); /* never past the new TOP (it would wrap) */
    OCR1A = (uint16_t)(top - 1u);
    if (TCCR1B != T1_RUN) {
        TCNT1 = 0;
        TCCR1B = T1_RUN;
    }
    SREG = s;
}

/* Debounced over three control steps (3 ms): a bouncing contact changes
 * the state once. NC contact to ground with the pull-up: high = active. */
static uint8_t hal_read_platform_limit(void *ctx)
{
    static uint8_t history, state = 1; /* active until read: nothing moves on a guess */
    (void)ctx;
    history = (uint8_t)(((history << 1) | ((LIMIT_PIN >> LIMIT_BIT) & 1u)) & 7u);
    if (history == 7u)
        state = 1;
    else if (history == 0u)
        state = 0;
    return state;
}

/* -- set-up ------------------------------------------------------------------- */
static void board_init(void)
{
    /* outputs low first: motors stopped, pump off, vibrators off */
    DIR_PORT &= (uint8_t)~DIR_MASK;
    DIR_DDR |= DIR_MASK;
    PUMP_EN_PORT &= (uint8_t)~(1u << PUMP_EN_BIT);
    PUMP_EN_DDR |= (uint8_t)(1u << PUMP_EN_BIT);
    BRAKE_PORT &= (uint8_t)~(1u << BRAKE_BIT); /* brakes engaged */
    BRAKE_DDR |= (uint8_t)(1u << BRAKE_BIT);
    VIB_PORT &= (uint8_t)~((1u << VIB1_BIT) | (1u << VIB2_BIT));
    VIB_DDR |= (uint8_t)((1u << VIB1_BIT) | (1u << VIB2_BIT));
    ESTOP_DDR &= (uint8_t)~(1u << ESTOP_BIT);
    ESTOP_PORT |= (uint8_t)(1u << ESTOP_BIT); /* pull-up */
    STEP_PORT &= (uint8_t)~((1u << STEP_BIT) | (1u << PDIR_BIT));
    STEP_DDR |= (uint8_t)((1u << STEP_BIT) | (1u << PDIR_BIT));
    LIMIT_DDR &= (uint8_t)~(1u << LIMIT_BIT);
    LIMIT_PORT |= (uint8_t)(1u << LIMIT_BIT); /* pull-up */

    /* timer 3 free-running at clk/1, no interrupt, no pin: the encoders'
     * select-to-clock wait (hal_read_encoders) */
    TCCR3A = 0;
    TCCR3B = (1u << CS30);

    /* platform steps: timer 1 CTC, stopped until the core asks for steps */
    TCCR1A = 0;
    TCCR1B = T1_STOP;
    OCR1A = 1999u;
    OCR1B = 10u;
    TIMSK1 = (1u << OCIE1A) | (1u << OCIE1B);

    /* motor PWM: timers 4 and 5, mode 10 (phase-correct, TOP = ICR), prescaler 1,
     * non-inverting on A, B and C */
    OCR4A = OCR4B = OCR4C = 0;
    OCR5A = OCR5B = OCR5C = 0;
    ICR4 = MOTOR_PWM_TOP;
    ICR5 = MOTOR_PWM_TOP;
    TCCR4A = (1u << COM4A1) | (1u << COM4B1) | (1u << COM4C1) | (1u << WGM41);
    TCCR4B = (1u << WGM43) | (1u << CS40);
    TCCR5A = (1u << COM5A1) | (1u << COM5B1) | (1u << COM5C1) | (1u << WGM51);
    TCCR5B = (1u << WGM53) | (1u << CS50);
    MOTOR4_DDR |= MOTOR4_MASK;
    MOTOR5_DDR |= MOTOR5_MASK;

    /* pump speed: timer 2 fast PWM, OC2B non-inverting, prescaler 1 (62.5 kHz) */
    OCR2B = 0;
    TCCR2A = (1u << COM2B1) | (1u << WGM21) | (1u << WGM20);
    TCCR2B = (1u << CS20);
    PUMP_PWM_DDR |= (uint8_t)(1u << PUMP_PWM_BIT);

    /* 1 kHz tick: timer 0 CTC, prescaler 64, 16 MHz / 64 / 250 */
    TCCR0A = (1u << WGM01);
    TCCR0B = (1u << CS01) | (1u << CS00);
    OCR0A = 249;
    OCR0B = 4; /* the control step 16 us after the tick: a step delayed (a lock, the one
                * before it) keeps the most of its millisecond */
    TIMSK0 = (1u << OCIE0A) | (1u << OCIE0B);

    /* UART0 250 000 baud: U2X, UBRR = 16 MHz / (8 * 250 000) - 1 = 7 (0 % error) */
    UCSR0A = (1u << U2X0);
    UBRR0 = 7;
    UCSR0C = (1u << UCSZ01) | (1u << UCSZ00);
    UCSR0B = (1u << RXEN0) | (1u << TXEN0) | (1u << RXCIE0);

    /* SPI master, mode 0 (AMT22), fosc/8 = 2 MHz (the AMT22's maximum); CS high */
    ENC_CS_PORT |= ENC_CS_MASK;
    ENC_CS_DDR |= ENC_CS_MASK;
    SPI_DDR |= (uint8_t)((1u << SPI_SS_BIT) | (1u << SPI_SCK_BIT) | (1u << SPI_MOSI_BIT));
    SPCR = (1u << SPE) | (1u << MSTR) | (1u << SPR0);
    SPSR = (1u << SPI2X);

    /* ADC: AVcc reference, channel 0, prescaler 128 (125 kHz), first conversion */
    ADMUX = (1u << REFS0) | LOOP_ADC_CHANNEL;
    ADCSRB = 0;
    ADCSRA = (1u << ADEN) | (1u << ADPS2) | (1u << ADPS1) | (1u << ADPS0) | (1u << ADSC);
}

static hp_core_t core;

/* -- the control step, in an interrupt ------------------------------------------ */
/* Timer 0's compare B, 0.5 ms after compare A's millisecond tick: the step
 * runs with interrupts on (the UART, the stepper and the tick go on during
 * it) and its own interrupt off (no step inside a step: an overrun is a late
 * next step, counted by the core). The main loop it interrupts keeps it out
 * only from hal_lock to hal_unlock (a frame's effect on the core's state). */
static volatile uint16_t period_ms = 1;   /* 1000 / the control rate */

/* One tick's step (every period_ms ticks), with interrupts on and the
 * step's own interrupt off. Entered and left with interrupts off. */
static void one_step(void)
{
    static uint16_t since;
    TIMSK0 &= (uint8_t)~(1u << OCIE0B); /* no step inside a step */
    TIFR0 = (uint8_t)(1u << OCF0B);     /* write one to clear: this tick is taken */
    sei();
    if (++since >= period_ms) {
        since = 0;
        hp_core_control_step(&core);
        wdt_reset(); /* only a board that steps stays alive */
    }
    cli();
    TIMSK0 |= (uint8_t)(1u << OCIE0B);
}

/* A tick whose compare came while the step's interrupt was off (a step that
 * ran long, the main loop's lock) runs now. The flag is looked at here, not
 * left to the interrupt: simavr drops an interrupt raised while disabled, the
 * ATmega keeps its flag; this works on both (the enable is on before the last
 * look: a compare after it is an interrupt on both). Interrupts off. */
static void steps_due(void)
{
    while (TIFR0 & (1u << OCF0B))
        one_step();
}

ISR(TIMER0_COMPB_vect)
{
    one_step();
    steps_due();
}

/* Called by the main loop only (never from the step). */
static void hal_lock(void *ctx)
{
    uint8_t s = SREG;
    (void)ctx;
    cli();
    TIMSK0 &= (uint8_t)~(1u << OCIE0B);
    SREG = s;
}

static void hal_unlock(void *ctx)
{
    uint8_t s = SREG;
    (void)ctx;
    cli();
    TIMSK0 |= (uint8_t)(1u << OCIE0B);
    steps_due(); /* one due meanwhile runs now, here, as the interrupt would */
    SREG = s;
}

static hp_hal_t board_hal = {
    0, HP_BOARD_CHANNELS, hal_millis, hal_read_encoders, hal_write_motors, hal_write_pump,
    hal_write_vibrators, hal_read_loop_current_ua, hal_read_estop, hal_uart_tx_byte,
    hal_platform_steps, hal_read_platform_limit,
    0, /* applied: no hook on the board */
    HP_ENC_BITS, 0, hal_micros, hal_uart_tx_bytes, hal_write_brake, hal_lock, hal_unlock,
};

/* The main loop: received bytes, in runs, to the core; the UART's replies;
 * the watchdog. The control steps interrupt it (above): a burst of bytes (a
 * go-back-N resend of a whole window) delays no step by more than the locked
 * part of one frame's handling. */
int main(void)
{
    uint16_t period_hz = 0;
    uint8_t overruns_seen = 0;
    board_hal.reset_cause = reset_cause;
    board_init();
    hp_core_init(&core, &board_hal);
    wdt_enable(WDTO_30MS);
    sei();
    for (;;) {
        uint16_t hz = hp_core_control_hz(&core);
        if (hz != period_hz) { /* a division when the rate changes (CONFIG) */
            uint16_t ms = hz ? (uint16_t)(1000u / hz) : 1u;
            uint8_t s = SREG;
            period_hz = hz;
            cli(); /* 16 bits the step's interrupt reads: not torn */
            period_ms = ms;
            SREG = s;
        }
        for (;;) {
            /* runs of at most RX_RUN bytes to the core. The ISR writes rx_head,
             * this loop rx_tail: each 16-bit index is read and written by the
             * other side with interrupts off (no torn half). */
            uint16_t head, tail = rx_tail, run;
            uint8_t s = SREG;
            cli();
            head = rx_head;
            SREG = s;
            if (head == tail)
                break;
            run = head > tail ? (uint16_t)(head - tail) : (uint16_t)(RX_RING - tail);
            if (run > RX_RUN)
                run = RX_RUN;
            hp_core_rx_bytes(&core, (const uint8_t *)rx_ring + tail, (uint8_t)run);
            tail = (uint16_t)((tail + run) & (RX_RING - 1u));
            cli();
            rx_tail = tail;
            SREG = s;
            hp_core_poll(&core); /* answers go out as they are made */
        }
        if (rx_overruns != overruns_seen) { /* 8-bit, read whole: no race */
            uint8_t n = rx_overruns;
            hp_core_rx_overrun(&core, (uint8_t)(n - overruns_seen));
            overruns_seen = n;
        }
        hp_core_poll(&core);
    }
}
