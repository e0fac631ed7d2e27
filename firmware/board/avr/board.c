/* The ATmega2560 board layer: implements firmware/core/hal.h on the Arduino
 * Mega 2560 and runs the core's main loop. Pins: pins.h (= docs/hardware.md).
 * No heap; every buffer is static. 16 MHz crystal assumed (F_CPU).
 *
 * Timer0  CTC 1 kHz: millis and the control tick flag
 * Timer2  fast PWM on OC2B: pump speed (RC-filtered, amplified to 0-10 V)
 * Timer4/5 phase-correct PWM, TOP 400 (20 kHz): the six H-bridge PWM inputs
 * UART0   250 000 baud 8N1 (U2X, UBRR 7: exact); RX interrupt into a 256-byte
 *         ring, TX from a 128-byte ring drained by the UDRE interrupt and filled
 *         by hp_core_poll through uart_tx_byte (the core never runs in an ISR)
 * SPI     master, mode 0, 2 MHz: AMT22-class encoders, one chip select each
 * ADC     A0, AVcc reference, one conversion started per control step */
#ifndef F_CPU
#define F_CPU 16000000UL
#endif

#include <avr/interrupt.h>
#include <avr/io.h>
#include <stdint.h>
#include <util/delay.h>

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

/* -- clock ---------------------------------------------------------------- */
static volatile uint32_t ms_clock;
static volatile uint8_t tick_flag;

ISR(TIMER0_COMPA_vect)
{
    ms_clock++;
    tick_flag = 1;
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

/* -- UART0 ---------------------------------------------------------------- */
static volatile uint8_t rx_ring[256];
static volatile uint8_t rx_head, rx_tail; /* 8-bit indices wrap at 256 */
static volatile uint8_t rx_overruns;
static volatile uint8_t tx_ring[128];
static volatile uint8_t tx_head, tx_tail; /* masked with 127 */

ISR(USART0_RX_vect)
{
    uint8_t b = UDR0;
    uint8_t next = (uint8_t)(rx_head + 1u);
    if (next == rx_tail) {
        rx_overruns++; /* the core sees a broken frame and NAKs / resyncs */
        return;
    }
    rx_ring[rx_head] = b;
    rx_head = next;
}

ISR(USART0_UDRE_vect)
{
    if (tx_head == tx_tail) {
        UCSR0B &= (uint8_t)~(1u << UDRIE0);
        return;
    }
    UDR0 = tx_ring[tx_tail];
    tx_tail = (uint8_t)((tx_tail + 1u) & 127u);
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
                dir |= (uint8_t)(1u << i);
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

/* -- e-stop ----------------------------------------------------------------- */
static uint8_t hal_read_estop(void *ctx)
{
    (void)ctx;
    /* NC contact to ground, pull-up: low = closed = not pressed; a press or a
     * broken wire opens the contact and the pull-up reads high = active. */
    return (ESTOP_PIN & (1u << ESTOP_BIT)) ? 1u : 0u;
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
static uint8_t enc_rr;    /* the channel read in full on this step */

#define ENC_REV (1u << HP_ENC_BITS)

static uint8_t spi_xfer(uint8_t b)
{
    SPDR = b;
    while (!(SPSR & (1u << SPIF)))
        ;
    return SPDR;
}

/* AMT22 check bits: K1 (bit 15) makes bits 15,13,..,1 odd, K0 (bit 14) bits
 * 14,12,..,0. Returns 1 if the word is consistent. Byte folds, no variable
 * shifts (the AVR has no barrel shifter): ~40 cycles. */
static uint8_t parity16(uint16_t w)
{
    uint8_t x = (uint8_t)((uint8_t)w ^ (uint8_t)(w >> 8));
    x ^= (uint8_t)(x >> 4);
    x ^= (uint8_t)(x >> 2);
    x ^= (uint8_t)(x >> 1);
    return (uint8_t)(x & 1u);
}

static uint8_t amt_check(uint16_t w)
{
    return (uint8_t)(parity16(w & 0xAAAAu) && parity16(w & 0x5555u));
}

/* One read of channel i: 0x00 0x00 (position) or 0x00 0xA0 0x00 0x00
 * (position, turns). Returns 1 and the words if every check bit is right. */
static uint8_t amt_read(uint8_t i, uint8_t full, uint16_t *pos, uint16_t *turns)
{
    uint16_t p, t = 0;
    ENC_CS_PORT &= (uint8_t)~(1u << i);
    _delay_us(2.5); /* CS low to the first clock */
    p = (uint16_t)spi_xfer(0x00) << 8;
    _delay_us(3); /* between bytes */
    p |= spi_xfer(full ? 0xA0 : 0x00);
    if (full) {
        _delay_us(3);
        t = (uint16_t)spi_xfer(0x00) << 8;
        _delay_us(3);
        t |= spi_xfer(0x00);
    }
    _delay_us(3); /* last clock to CS high */
    ENC_CS_PORT |= (uint8_t)(1u << i);
    *pos = p;
    *turns = t;
    /* a missing encoder reads 0xFFFF (MISO pulled up): fails the check bits */
    return (uint8_t)(amt_check(p) && (!full || amt_check(t)));
}

static void hal_read_encoders(void *ctx, int32_t *counts, uint8_t *ok, uint8_t n)
{
    uint8_t i;
    (void)ctx;
    for (i = 0; i < n; i++) {
        uint16_t w, tw, p;
        uint8_t full = (uint8_t)(i == enc_rr || !(enc_valid & (1u << i)));
        if (i >= HP_BOARD_CHANNELS) {
            counts[i] = 0;
            ok[i] = 0;
            continue;
        }
        if (!amt_read(i, full, &w, &tw)) {
            ok[i] = 0;
            enc_valid &= (uint8_t)~(1u << i);
            continue;
        }
        p = (uint16_t)(w & 0x3FFFu) >> (14 - HP_ENC_BITS);
        if (full) {
            enc_turns[i] = (int16_t)(tw << 2) >> 2; /* 14-bit two's complement */
        } else {
            int16_t d = (int16_t)(p - enc_pos[i]);
            if (d > (int16_t)(ENC_REV / 2u))
                enc_turns[i]--; /* wrapped backwards through 0 */
            else if (d < -(int16_t)(ENC_REV / 2u))
                enc_turns[i]++;
        }
        enc_pos[i] = p;
        enc_valid |= (uint8_t)(1u << i);
        counts[i] = ((int32_t)enc_turns[i] + ENC_TURN_OFFSET) * (int32_t)ENC_REV + (int32_t)p;
        ok[i] = 1;
    }
    enc_rr = (uint8_t)(enc_rr + 1u >= HP_BOARD_CHANNELS ? 0u : enc_rr + 1u);
}

/* -- set-up ------------------------------------------------------------------- */
static void board_init(void)
{
    /* outputs low first: motors stopped, pump off, vibrators off */
    DIR_PORT &= (uint8_t)~DIR_MASK;
    DIR_DDR |= DIR_MASK;
    PUMP_EN_PORT &= (uint8_t)~(1u << PUMP_EN_BIT);
    PUMP_EN_DDR |= (uint8_t)(1u << PUMP_EN_BIT);
    VIB_PORT &= (uint8_t)~((1u << VIB1_BIT) | (1u << VIB2_BIT));
    VIB_DDR |= (uint8_t)((1u << VIB1_BIT) | (1u << VIB2_BIT));
    ESTOP_DDR &= (uint8_t)~(1u << ESTOP_BIT);
    ESTOP_PORT |= (uint8_t)(1u << ESTOP_BIT); /* pull-up */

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
    TIMSK0 = (1u << OCIE0A);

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
static const hp_hal_t board_hal = {
    0, HP_BOARD_CHANNELS, hal_millis, hal_read_encoders, hal_write_motors, hal_write_pump,
    hal_write_vibrators, hal_read_loop_current_ua, hal_read_estop, hal_uart_tx_byte,
    0, /* applied: no hook on the board */
};

int main(void)
{
    uint32_t last = 0;
    board_init();
    hp_core_init(&core, &board_hal);
    sei();
    for (;;) {
        while (rx_tail != rx_head) {
            uint8_t b = rx_ring[rx_tail];
            rx_tail = (uint8_t)(rx_tail + 1u);
            hp_core_rx_byte(&core, b);
        }
        if (tick_flag) {
            uint32_t now = hal_millis(0);
            uint16_t hz = hp_core_control_hz(&core);
            uint32_t period = hz ? 1000u / hz : 1u;
            tick_flag = 0;
            if (now - last >= period) {
                last = now;
                hp_core_control_step(&core);
            }
        }
        hp_core_poll(&core);
    }
}
