/* hoseprint_sim: the firmware ELF (firmware/build/hoseprint.elf) in libsimavr
 * with its UART0 on a pseudo-terminal and a plant on its pins. docs/hardware.md
 * ("simavr") says what is modelled and how time runs.
 *
 *   hoseprint_sim [--speed X] [--profile FILE] [--applied FILE] ELF
 *
 * Prints "pty PATH" on stdout once the board runs. With --profile, the cycles
 * spent at each program address are written to FILE at quit ("ADDR CYCLES" in
 * hex and decimal, one a line: firmware/bench/README.md maps them to functions),
 * and those of the slow control periods only (chip select 0 to chip select 0
 * over 1.5 ms, or $HOSEPRINT_SIM_SLOW_US) to FILE.slow. With
 * $HOSEPRINT_SIM_TRACE=FILE, each chip select 0 fall (a control step) is a
 * line "c CYCLE" in FILE, each byte fed to RX0 "r CYCLE BYTE" and each byte out
 * of TX0 "t CYCLE BYTE" (what made a step late: the bytes around it). With
 * --applied FILE (or $HOSEPRINT_SIM_APPLIED=FILE), the board's own record of
 * what it applied: each control step (chip select 0 falls) the harness reads
 * the core's last_applied_index in the AVR's memory (the ELF's symbol "core",
 * the field's offset as avr-gcc lays it out: core_offsets.c) and writes each
 * new value as "applied INDEX T" (T: simulated time, s), each reset as
 * "reset T" (after it an index is new again once the core has none), one line
 * at a time, as the virtual rig's record does (drive/sim/serve.py). The harness
 * reads it between two instructions: the firmware's timing is not changed. With
 * $HOSEPRINT_SIM_DEBUG set, each reset prints the PC it interrupted on
 * stderr (where a watchdog caught the firmware). Simulated time is paced to
 * wall time x X (default 1: real time; it lags, never leads, when the host is
 * too slow). Commands on stdin, one per line, each answered by one line:
 *   current UA     loop current on A0 in uA (default 12000)
 *   estop 0|1      1 = e-stop contact open (pin high), 0 = closed (pin low)
 *   encfail CH 0|1 1 = encoder CH answers 0xFF bytes (fails its parity)
 *   encword CH WORD the next read of encoder CH answers the position word WORD
 *                  (hex, check bits included: a word the line corrupted)
 *   encnoise CH N  the next N reads of encoder CH answer random words (seeded)
 *   encstuck CH 0|1 1 = encoder CH answers the position it had then, for ever
 *   encturns CH K  encoder CH's turn counter is K turns off (it lost its count)
 *   encturnsonce CH K the next full read of encoder CH (the one that reads its
 *                  turn word) answers turns K off, once (a word the line
 *                  corrupted into another valid one); "state" counts the
 *                  one-shots not yet read (turns_pending)
 *   invert CH 0|1  1 = motor CH is wired backwards
 *   jam CH 0|1     1 = capstan CH cannot turn
 *   load CH PERMILLE a tension on tendon CH worth PERMILLE of full duty, paying
 *                  it out (the duty that holds it still is -PERMILLE)
 *   brakes 0|1     1 (default) = the motors have brakes: with the brake output
 *                  (PA7) low the capstans do not turn
 *   adcspike UA    the next ADC conversion reads UA (one noisy sample)
 *   estopblip US   the e-stop contact opens for US microseconds, then closes
 *   spihang 0|1    1 = the SPI bus never completes a byte (the firmware hangs in
 *                  its busy-wait: the watchdog must reset it)
 *   peek ADDR N    N <= 64 bytes of the data space from ADDR (hex; a variable's
 *                  address from avr-nm): "peek ADDR b0 b1 .." in hex
 *   state          "state t_us=.. last_rx_us=.. last_tx_us=.. zero_since_us=.. counts=c0,..,c5
 *                   duty=d0,..,d5 pump=EN,OCR2B pind=.. enc_reads=.. cs0_cycles=..
 *                   cs_low_cycles=.. spi_bytes=.. max_step_us=.. brake=B resets=R
 *                   vib=V turns_pending=N": simulated time, the time of the
 *                   last byte fed to RX0 and out of TX0, since when all duties are 0 (-1: not), the
 *                   plant's counts (as the board should read them) and signed duties
 *                   in per mille, the pump pins, chip-select 0 falls (= control
 *                   steps), the last CS0 read's length, all CS-low time, SPI bytes,
 *                   the longest interval between two steps since resetmax, the brake
 *                   output (1 engaged), the resets the AVR went through since start
 *                   (a watchdog's, say), the vibrator pins (bit 0 PG0, bit 1 PG1),
 *                   the encturnsonce one-shots not yet read
 *   resetmax       restart that maximum
 *   platform POS SWITCH min|max  the platform plant: the carriage at POS steps,
 *                  the limit switch closed at or below (min) / above (max) SWITCH
 *   platform       "platform pos=.. switch=0|1 pulses=.. min_pulse_us=..": the
 *                  carriage (steps counted on the STEP pin, signed by DIR), the
 *                  switch's state, pulses counted, the shortest high time seen
 *   quit
 * Plant per channel: duty d = OCR/400 signed by the DIR pin; the capstan speed
 * follows w' = (d * W - w) / TAU (first order: motor + 100:1 gearbox), the
 * angle integrates w, the encoder reports it as an AMT22 12-bit + 14-bit-turns
 * word pair. W = 5300 rpm / 100 = 53 rpm at the capstan (paper), TAU = 20 ms
 * (assumed: a small DC motor's mechanical time constant, reflected). */
#define _GNU_SOURCE
#include <errno.h>
#include <fcntl.h>
#include <math.h>
#include <pty.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/select.h>
#include <termios.h>
#include <time.h>
#include <unistd.h>
#include <elf.h>

#include <simavr/avr_adc.h>
#include <simavr/avr_ioport.h>
#include <simavr/avr_uart.h>
#include <simavr/sim_avr.h>
#include <simavr/sim_elf.h>
#include <simavr/sim_irq.h>
#include <simavr/sim_time.h>

#include "core_offsets.h" /* generated by the Makefile from core_offsets.c */
#include "hp_proto.h"     /* HP_LAST_INDEX_NONE */

#define F_CPU 16000000u
#define NCH 6
#define COUNTS_PER_REV 4096.0
#define W_REV_S (5300.0 / 100.0 / 60.0)
#define TAU_S 0.020
#define PLANT_DT_CYCLES 1600u /* 100 us */
/* a byte from the host every 704 cycles: simavr's UART takes 11 bits a byte
 * (it counts a parity bit whether or not one is configured) and hands the
 * firmware one byte each 704 cycles; bytes fed at the line's 640 pile up in its
 * 64-byte FIFO during a long burst and the 65th is lost (a harness artefact:
 * the real UART keeps up with the line). 227 kbaud, not 250. */
#define BYTE_CYCLES 704u
#define PWM_TOP 400.0

/* ATmega2560 data-space addresses (datasheet, register summary) */
#define A_PORTA 0x22
#define A_PORTC 0x28
#define A_PORTG 0x34
#define A_MCUSR 0x54
#define BRAKE_BIT 7 /* PA7: high releases the brakes */
#define A_PIND 0x29
#define A_SPCR 0x4C
#define A_SPSR 0x4D
#define A_SPDR 0x4E
#define IO_OF(a) ((a) - 32)
#define A_PORTA_BIT(i) (1u << (i))
#define A_OCR2B 0xB4
static const uint16_t a_ocr[NCH] = {0xA8, 0xAA, 0xAC, 0x128, 0x12A, 0x12C};

static avr_t *avr;
static double angle_rev[NCH], speed_rev_s[NCH];
static int enc_fail[NCH];
/* fault injection (the commands above) */
static int enc_word_once[NCH] = {-1, -1, -1, -1, -1, -1};
static int enc_noise[NCH], enc_stuck[NCH], enc_turns_off[NCH], motor_inverted[NCH], jammed[NCH];
static int enc_turns_once[NCH]; /* one full read K turns off (0: none pending) */
static int32_t spi_turns;       /* the turns latched at the select, for a one-shot */
static int32_t enc_stuck_at[NCH];
static double load_permille[NCH];
static int brakes_fitted = 1, spi_hang;
static long adc_spike_ua = -1;
static uint64_t estop_blip_until;
static unsigned long resets;
static uint32_t noise_state = 12345u;
static const char *profile_path;
static uint64_t *profile; /* cycles per word address of the flash */
/* the same, of the slow control periods only (CS0 to CS0 over 1.5 ms): the
 * instructions of the current period, added in when it turns out slow */
#define WIN_MAX 65536u
static uint64_t *slow_profile, slow_periods, slow_cycles = F_CPU / 1000u * 3u / 2u;
static uint32_t win_pc[WIN_MAX], win_cycles[WIN_MAX], win_n;
static uint8_t spi_word[4];
static int spi_idx = -1, spi_ch = -1;
static uint64_t last_rx_cycle, zero_since_cycle, last_tx_cycle;
static int all_zero = 1;
static int pty_master = -1;
static uint8_t rx_q[4096];
static size_t rx_q_head, rx_q_len;
static uint32_t loop_ua = 12000;
static int estop_level;
static unsigned long enc_reads; /* chip-select 0 falling edges: control steps */
static uint64_t cs0_cycle, cs0_last_len, max_step_cycles; /* longest CS0-to-CS0 gap */
static unsigned long spi_bytes;
static uint64_t cs_fall[NCH], cs_low_cycles; /* chip-select low time, all channels */
/* the platform plant: a stepper driver counting rising edges on STEP (PB5),
 * the direction from DIR (PB6); a limit switch on PG2 closed beyond
 * plat_switch (NC contact: the pin reads high when active) */
#define A_PORTB 0x25
#define A_PING 0x32
static long long plat_pos, plat_switch;
static int plat_at_max, plat_level;
static unsigned long plat_pulses;
static uint64_t plat_rise_cycle, plat_min_high = ~(uint64_t)0; /* the e-stop pin's level: 1 = contact open */

static double duty(int i)
{
    uint16_t ocr = (uint16_t)(avr->data[a_ocr[i]] | avr->data[a_ocr[i] + 1] << 8);
    double d = ocr / PWM_TOP;
    if (d > 1.0)
        d = 1.0;
    return (avr->data[A_PORTA] & A_PORTA_BIT(i)) ? d : -d;
}

static int32_t counts_of(int i)
{
    double c = floor(angle_rev[i] * COUNTS_PER_REV);
    return (int32_t)c;
}

static avr_cycle_count_t plant_step(avr_t *a, avr_cycle_count_t when, void *p)
{
    const double dt = PLANT_DT_CYCLES / (double)F_CPU;
    int i, zero = 1;
    (void)a;
    (void)p;
    int braked = brakes_fitted && !((avr->data[A_PORTA] >> BRAKE_BIT) & 1u);
    for (i = 0; i < NCH; i++) {
        double d = duty(i);
        if (d != 0.0)
            zero = 0;
        if (motor_inverted[i])
            d = -d;
        d += load_permille[i] / 1000.0; /* a tension pays the tendon out */
        if (jammed[i] || braked) {
            speed_rev_s[i] = 0.0;
            continue;
        }
        speed_rev_s[i] += (d * W_REV_S - speed_rev_s[i]) * (1.0 - exp(-dt / TAU_S));
        angle_rev[i] += speed_rev_s[i] * dt;
    }
    /* the pin follows the contact whatever the firmware writes to PORTD (the
     * pull-up): simavr keeps the last external level only until a PORT write;
     * a blip opens it for a while */
    {
        int level = estop_level || when < estop_blip_until;
        if (((avr->data[A_PIND] >> 7) & 1u) != (unsigned)level) {
            avr_irq_t *pin = avr_io_getirq(avr, AVR_IOCTL_IOPORT_GETIRQ('D'), 7);
            avr_raise_irq(pin, !level);
            avr_raise_irq(pin, level);
        }
    }
    plat_level = plat_at_max ? plat_pos >= plat_switch : plat_pos <= plat_switch;
    if (((avr->data[A_PING] >> 2) & 1u) != (unsigned)plat_level) {
        avr_irq_t *pin = avr_io_getirq(avr, AVR_IOCTL_IOPORT_GETIRQ('G'), 2);
        avr_raise_irq(pin, !plat_level);
        avr_raise_irq(pin, plat_level);
    }
    if (zero && !all_zero)
        zero_since_cycle = when;
    all_zero = zero;
    return when + PLANT_DT_CYCLES;
}

/* AMT22 word: 14 data bits, K1 (bit 15) odd parity of the odd bits, K0 (bit 14)
 * of the even bits */
static uint16_t amt_word(uint16_t v)
{
    int odd = 0, even = 0, b;
    v &= 0x3FFF;
    for (b = 0; b < 14; b += 2) {
        even ^= (v >> b) & 1;
        odd ^= (v >> (b + 1)) & 1;
    }
    return (uint16_t)(v | (!odd) << 15 | (!even) << 14);
}

static void step_changed(struct avr_irq_t *irq, uint32_t value, void *param)
{
    static uint32_t last;
    (void)irq;
    (void)param;
    if (value == last)
        return; /* a write to PORTB that left STEP as it was */
    last = value;
    if (value) {
        plat_pulses++;
        plat_pos += (avr->data[A_PORTB] >> 6) & 1u ? 1 : -1;
        plat_rise_cycle = avr->cycle;
    } else if (plat_rise_cycle && avr->cycle - plat_rise_cycle < plat_min_high) {
        plat_min_high = avr->cycle - plat_rise_cycle;
    }
}

static FILE *trace_f; /* $HOSEPRINT_SIM_TRACE */

/* the record of applied indices (--applied): the core's field in the data
 * space, the last value written, and whether the core has been seen with no
 * index since the last reset (before hp_core_init the field holds what the
 * last run left, or the zeroed .bss: not an index the board applied) */
static FILE *applied_f;
static uint32_t applied_addr, applied_last = HP_LAST_INDEX_NONE;
static int applied_armed;

static void applied_step(void)
{
    const uint8_t *p = avr->data + applied_addr;
    uint32_t k = (uint32_t)p[0] | (uint32_t)p[1] << 8 | (uint32_t)p[2] << 16 |
                 (uint32_t)p[3] << 24;
    if (!applied_armed) {
        applied_armed = k == HP_LAST_INDEX_NONE;
        return;
    }
    if (k == HP_LAST_INDEX_NONE || k == applied_last)
        return;
    applied_last = k;
    fprintf(applied_f, "applied %lu %.6f\n", (unsigned long)k, avr->cycle / (double)F_CPU);
}

/* the data-space address of the object NAME in the ELF's symbol table (the
 * linker's 0x800000 offset removed) and its size; 0 when found */
static int elf_object(const char *path, const char *name, uint32_t *addr, uint32_t *size)
{
    FILE *f = fopen(path, "rb");
    long len;
    uint8_t *img = 0;
    int rc = -1;
    if (!f)
        return -1;
    if (fseek(f, 0, SEEK_END) == 0 && (len = ftell(f)) > (long)sizeof(Elf32_Ehdr) &&
        fseek(f, 0, SEEK_SET) == 0 && (img = malloc((size_t)len)) &&
        fread(img, 1, (size_t)len, f) == (size_t)len) {
        const Elf32_Ehdr *eh = (const Elf32_Ehdr *)img;
        const Elf32_Shdr *sh = (const Elf32_Shdr *)(img + eh->e_shoff);
        int i;
        if (memcmp(eh->e_ident, ELFMAG, SELFMAG) != 0 || eh->e_ident[EI_CLASS] != ELFCLASS32 ||
            eh->e_shoff + (uint64_t)eh->e_shnum * sizeof *sh > (uint64_t)len)
            goto done;
        for (i = 0; i < eh->e_shnum; i++) {
            const Elf32_Sym *sym = (const Elf32_Sym *)(img + sh[i].sh_offset);
            const Elf32_Shdr *str = sh + sh[i].sh_link;
            uint32_t k, n = sh[i].sh_size / sizeof *sym;
            if (sh[i].sh_type != SHT_SYMTAB || sh[i].sh_link >= eh->e_shnum ||
                sh[i].sh_offset + (uint64_t)sh[i].sh_size > (uint64_t)len ||
                str->sh_offset + (uint64_t)str->sh_size > (uint64_t)len)
                continue;
            for (k = 0; k < n; k++) {
                const char *s = (const char *)img + str->sh_offset + sym[k].st_name;
                if (ELF32_ST_TYPE(sym[k].st_info) == STT_OBJECT && sym[k].st_name < str->sh_size &&
                    strncmp(s, name, str->sh_size - sym[k].st_name) == 0 &&
                    (sym[k].st_value & 0xFF0000u) == 0x800000u) {
                    *addr = sym[k].st_value & 0xFFFFu;
                    *size = sym[k].st_size;
                    rc = 0;
                    goto done;
                }
            }
        }
    }
done:
    free(img);
    fclose(f);
    return rc;
}

/* --applied: find the core in ELF and open FILE; 0 when it can record */
static int applied_open(const char *elf, const char *path)
{
    uint32_t addr, size;
    if (elf_object(elf, "core", &addr, &size) != 0) {
        fprintf(stderr, "hoseprint_sim: --applied: no object \"core\" in %s's symbols\n", elf);
        return -1;
    }
    if (size != HP_SIM_CORE_SIZE || addr + size > 0x2200u) {
        fprintf(stderr, "hoseprint_sim: --applied: \"core\" in %s is %u B at 0x%x, hp_core_t"
                " is %u B (the ELF and the harness were built from other sources: make "
                "firmware simavr-harness)\n", elf, size, addr, HP_SIM_CORE_SIZE);
        return -1;
    }
    applied_f = fopen(path, "w");
    if (!applied_f) {
        fprintf(stderr, "hoseprint_sim: --applied: cannot write %s: %s\n", path,
                strerror(errno));
        return -1;
    }
    setvbuf(applied_f, 0, _IOLBF, 0); /* a line is in the file once it is written */
    applied_addr = addr + HP_SIM_OFF_LAST_APPLIED_INDEX;
    return 0;
}
static void cs_changed(struct avr_irq_t *irq, uint32_t value, void *param)
{
    int ch = (int)(intptr_t)param;
    (void)irq;
    if (ch == 0 && value == 0) {
        if (trace_f) fprintf(trace_f, "c %llu\n", (unsigned long long)avr->cycle);
        if (applied_f)
            applied_step();
        enc_reads++;
        if (cs0_cycle && avr->cycle - cs0_cycle > max_step_cycles)
            max_step_cycles = avr->cycle - cs0_cycle;
        if (slow_profile && cs0_cycle && avr->cycle - cs0_cycle > slow_cycles) {
            uint32_t k;
            slow_periods++;
            for (k = 0; k < win_n; k++)
                slow_profile[win_pc[k]] += win_cycles[k];
        }
        win_n = 0;
        cs0_cycle = avr->cycle;
    } else if (ch == 0) {
        cs0_last_len = avr->cycle - cs0_cycle;
    }
    if (value == 0)
        cs_fall[ch] = avr->cycle;
    else
        cs_low_cycles += avr->cycle - cs_fall[ch];
    if (value == 0) { /* selected: latch the position now */
        int32_t c = enc_stuck[ch] ? enc_stuck_at[ch] : counts_of(ch);
        int32_t turns, pos;
        uint16_t wp, wt;
        turns = (int32_t)floor(c / COUNTS_PER_REV);
        pos = c - turns * 4096;
        wp = amt_word((uint16_t)(pos << 2));
        wt = amt_word((uint16_t)((turns + enc_turns_off[ch]) & 0x3FFF));
        spi_turns = turns + enc_turns_off[ch];
        if (enc_fail[ch])
            wp = wt = 0xFFFF;
        if (enc_word_once[ch] >= 0) {
            wp = (uint16_t)enc_word_once[ch];
            enc_word_once[ch] = -1;
        }
        if (enc_noise[ch] > 0) {
            enc_noise[ch]--;
            noise_state = noise_state * 1103515245u + 12345u;
            wp = (uint16_t)(noise_state >> 16);
            noise_state = noise_state * 1103515245u + 12345u;
            wt = (uint16_t)(noise_state >> 16);
        }
        spi_word[0] = (uint8_t)(wp >> 8);
        spi_word[1] = (uint8_t)wp;
        spi_word[2] = (uint8_t)(wt >> 8);
        spi_word[3] = (uint8_t)wt;
        spi_ch = ch;
        spi_idx = 0;
    } else if (spi_ch == ch) {
        spi_ch = -1;
        spi_idx = -1;
    }
}

/* The SPI bus. simavr 1.6 completes every SPI byte after a fixed 100 us,
 * whatever the clock rate in SPCR/SPSR (a 2 MHz byte takes 4 us), which would
 * make six encoder reads take 1.2 ms of a 1 ms step. So the harness replaces
 * simavr's SPDR handlers with this model: a write starts a byte, SPIF is set
 * and the slave's byte is in SPDR 8 SCK periods later (SPR1:0 and SPI2X give
 * the divider). Only master mode with polled SPIF is modelled (the board's). */
static uint8_t spi_reply;

static avr_cycle_count_t spi_done(avr_t *a, avr_cycle_count_t when, void *p)
{
    (void)p;
    a->data[A_SPDR] = spi_reply;
    a->data[A_SPSR] |= 0x80u; /* SPIF */
    return 0;
    (void)when;
}

static void spdr_write(avr_t *a, avr_io_addr_t addr, uint8_t v, void *param)
{
    static const unsigned div[4] = {4, 16, 64, 128};
    unsigned d = div[a->data[A_SPCR] & 3u];
    (void)param;
    (void)v;
    if (a->data[A_SPSR] & 1u) /* SPI2X */
        d /= 2u;
    a->data[A_SPSR] &= (uint8_t)~0x80u;
    a->data[addr] = v;
    spi_reply = 0xFF; /* no device selected: MISO pulled high */
    if (spi_ch >= 0 && spi_idx == 2 && enc_turns_once[spi_ch] && !enc_fail[spi_ch] &&
        !enc_noise[spi_ch]) { /* a full read: its turn word, once, off */
        uint16_t wt = amt_word((uint16_t)((spi_turns + enc_turns_once[spi_ch]) & 0x3FFF));
        spi_word[2] = (uint8_t)(wt >> 8);
        spi_word[3] = (uint8_t)wt;
        enc_turns_once[spi_ch] = 0;
    }
    if (spi_ch >= 0 && spi_idx >= 0 && spi_idx < 4)
        spi_reply = spi_word[spi_idx++];
    spi_bytes++;
    if (!spi_hang) /* hung: SPIF never comes */
        avr_cycle_timer_register(a, 8u * d, spi_done, 0);
}

static uint8_t spdr_read(avr_t *a, avr_io_addr_t addr, void *param)
{
    (void)param;
    return a->data[addr];
}

static void uart_out(struct avr_irq_t *irq, uint32_t value, void *param)
{
    uint8_t b = (uint8_t)value;
    (void)irq;
    (void)param;
    last_tx_cycle = avr->cycle;
    if (trace_f) fprintf(trace_f, "t %llu %u\n", (unsigned long long)avr->cycle, b);
    if (pty_master >= 0 && write(pty_master, &b, 1) != 1) {
        /* the host is not reading (or gone): the byte is lost, as on a wire */
    }
}

static avr_cycle_count_t uart_feed(avr_t *a, avr_cycle_count_t when, void *p)
{
    (void)a;
    (void)p;
    if (rx_q_len) {
        uint8_t b = rx_q[rx_q_head];
        rx_q_head = (rx_q_head + 1) % sizeof rx_q;
        rx_q_len--;
        avr_raise_irq(avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_INPUT), b);
        last_rx_cycle = when;
        if (trace_f) fprintf(trace_f, "r %llu %u\n", (unsigned long long)when, b);
    }
    return when + BYTE_CYCLES;
}

static void adc_trigger(struct avr_irq_t *irq, uint32_t value, void *param)
{
    /* a conversion starts: offer A0's voltage, V = I * 250 ohm */
    (void)irq;
    (void)value;
    (void)param;
    uint32_t ua = loop_ua;
    if (adc_spike_ua >= 0) {
        ua = (uint32_t)adc_spike_ua;
        adc_spike_ua = -1;
    }
    avr_raise_irq(avr_io_getirq(avr, AVR_IOCTL_ADC_GETIRQ, ADC_IRQ_ADC0),
                  (uint32_t)(ua * 250u / 1000u));
}

static void set_estop(int active)
{
    estop_level = active ? 1 : 0;
    avr_raise_irq(avr_io_getirq(avr, AVR_IOCTL_IOPORT_GETIRQ('D'), 7), active ? 1 : 0);
}

static double wall_s(void)
{
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return t.tv_sec + t.tv_nsec * 1e-9;
}

/* simavr's avr_reset (a watchdog's) drops every cycle timer: the plant and
 * the UART feed start again, and the reset is counted */
static void (*core_reset)(avr_t *);
static uint32_t run_pc; /* the PC of the instruction running (the one a reset interrupts) */
static void board_reset(avr_t *a)
{
    if (getenv("HOSEPRINT_SIM_DEBUG"))
        fprintf(stderr, "reset at %llu us pc=%x sp=%x sreg_i=%d\n",
                (unsigned long long)(a->cycle / 16), run_pc,
                a->data[0x5d] | a->data[0x5e] << 8, a->sreg[7]);
    if (core_reset)
        core_reset(a);
    resets++;
    if (applied_f) {
        fprintf(applied_f, "reset %.6f\n", a->cycle / (double)F_CPU);
        applied_armed = 0;
        applied_last = HP_LAST_INDEX_NONE;
    }
    spi_ch = spi_idx = -1;
    avr_cycle_timer_register(a, PLANT_DT_CYCLES, plant_step, 0);
    avr_cycle_timer_register(a, BYTE_CYCLES, uart_feed, 0);
}

static int channel_cmd(const char *line)
{
    char name[16];
    long ch, v;
    unsigned long w;
    if (sscanf(line, "encword %ld %lx", &ch, &w) == 2 && ch >= 0 && ch < NCH) {
        enc_word_once[ch] = (int)(w & 0xFFFFu);
    } else if (sscanf(line, "%15s %ld %ld", name, &ch, &v) == 3 && ch >= 0 && ch < NCH) {
        if (strcmp(name, "encnoise") == 0)
            enc_noise[ch] = (int)v;
        else if (strcmp(name, "encstuck") == 0) {
            enc_stuck[ch] = (int)v;
            enc_stuck_at[ch] = counts_of((int)ch);
        } else if (strcmp(name, "encturns") == 0)
            enc_turns_off[ch] = (int)v;
        else if (strcmp(name, "encturnsonce") == 0)
            enc_turns_once[ch] = (int)v;
        else if (strcmp(name, "invert") == 0)
            motor_inverted[ch] = (int)v;
        else if (strcmp(name, "jam") == 0)
            jammed[ch] = (int)v;
        else if (strcmp(name, "load") == 0)
            load_permille[ch] = (double)v;
        else
            return 0;
    } else {
        return 0;
    }
    printf("ok %s\n", line);
    return 1;
}

static int turns_pending(void)
{
    int i, n = 0;
    for (i = 0; i < NCH; i++)
        n += enc_turns_once[i] != 0;
    return n;
}

static const char *slow_path(void) /* FILE.slow */
{
    static char buf[1024];
    snprintf(buf, sizeof buf, "%s.slow", profile_path);
    return buf;
}

static void command(char *line)
{
    unsigned long a, b;
    int i;
    if (channel_cmd(line)) {
        fflush(stdout);
        return;
    }
    if (sscanf(line, "current %lu", &a) == 1) {
        loop_ua = (uint32_t)a;
        printf("ok current %lu\n", a);
    } else if (sscanf(line, "estop %lu", &a) == 1) {
        set_estop((int)a);
        printf("ok estop %lu\n", a);
    } else if (sscanf(line, "encfail %lu %lu", &a, &b) == 2 && a < NCH) {
        enc_fail[a] = (int)b;
        printf("ok encfail %lu %lu\n", a, b);
    } else if (sscanf(line, "brakes %lu", &a) == 1) {
        brakes_fitted = (int)a;
        printf("ok brakes %lu\n", a);
    } else if (sscanf(line, "adcspike %lu", &a) == 1) {
        adc_spike_ua = (long)a;
        printf("ok adcspike %lu\n", a);
    } else if (sscanf(line, "estopblip %lu", &a) == 1) {
        estop_blip_until = avr->cycle + (uint64_t)a * 16u;
        printf("ok estopblip %lu\n", a);
    } else if (sscanf(line, "spihang %lu", &a) == 1) {
        spi_hang = (int)a;
        printf("ok spihang %lu\n", a);
    } else if (sscanf(line, "peek %lx %lu", &a, &b) == 2 && a < 0x2200u && b <= 64u &&
               a + b <= 0x2200u) {
        /* the board's data space (registers, I/O, SRAM) at a..a+b-1, hex: a
         * variable's address from avr-nm on the ELF, for a look inside */
        printf("peek %lx", a);
        for (i = 0; i < (int)b; i++)
            printf(" %02x", avr->data[a + (unsigned long)i]);
        printf("\n");
    } else if (strncmp(line, "resetmax", 8) == 0) {
        max_step_cycles = 0;
        printf("ok resetmax\n");
    } else if (strncmp(line, "state", 5) == 0) {
        printf("state t_us=%llu last_rx_us=%llu last_tx_us=%llu zero_since_us=%lld counts=",
               (unsigned long long)(avr->cycle / 16), (unsigned long long)(last_rx_cycle / 16),
               (unsigned long long)(last_tx_cycle / 16),
               all_zero ? (long long)(zero_since_cycle / 16) : -1LL);
        for (i = 0; i < NCH; i++)
            printf("%s%ld", i ? "," : "", (long)counts_of(i) + 8192L * 4096L);
        printf(" duty=");
        for (i = 0; i < NCH; i++)
            printf("%s%d", i ? "," : "", (int)lround(duty(i) * 1000.0));
        printf(" pump=%d,%d pind=%02x enc_reads=%lu cs0_cycles=%llu cs_low_cycles=%llu"
               " spi_bytes=%lu max_step_us=%llu brake=%d resets=%lu vib=%d turns_pending=%d\n",
               (avr->data[A_PORTA] >> 6) & 1, avr->data[A_OCR2B], avr->data[A_PIND], enc_reads,
               (unsigned long long)cs0_last_len, (unsigned long long)cs_low_cycles, spi_bytes,
               (unsigned long long)(max_step_cycles / 16),
               !((avr->data[A_PORTA] >> BRAKE_BIT) & 1u), resets, avr->data[A_PORTG] & 3,
               turns_pending());
    } else if (strncmp(line, "platform ", 9) == 0) {
        long long pos, sw;
        char side[8];
        if (sscanf(line + 9, "%lld %lld %7s", &pos, &sw, side) == 3 &&
            (strcmp(side, "min") == 0 || strcmp(side, "max") == 0)) {
            plat_pos = pos;
            plat_switch = sw;
            plat_at_max = strcmp(side, "max") == 0;
            printf("ok platform %lld %lld %s\n", pos, sw, side);
        } else {
            printf("error platform POS SWITCH min|max: %s\n", line);
        }
    } else if (strncmp(line, "platform", 8) == 0) {
        printf("platform pos=%lld switch=%d pulses=%lu min_pulse_us=%.2f\n", plat_pos,
               plat_level, plat_pulses,
               plat_min_high == ~(uint64_t)0 ? -1.0 : plat_min_high / 16.0);
    } else if (strncmp(line, "quit", 4) == 0) {
        if (profile) {
            FILE *pf = fopen(profile_path, "w");
            uint32_t a;
            for (a = 0; pf && a < 0x20000u; a++)
                if (profile[a])
                    fprintf(pf, "%x %llu\n", 2u * a, (unsigned long long)profile[a]);
            if (pf)
                fclose(pf);
            pf = fopen(slow_path(), "w");
            if (pf)
                fprintf(pf, "# %llu slow periods\n", (unsigned long long)slow_periods);
            for (a = 0; pf && a < 0x20000u; a++)
                if (slow_profile[a])
                    fprintf(pf, "%x %llu\n", 2u * a, (unsigned long long)slow_profile[a]);
            if (pf)
                fclose(pf);
        }
        exit(0);
    } else {
        printf("error unknown command: %s\n", line);
    }
    fflush(stdout);
}

static void poll_io(void)
{
    fd_set r;
    struct timeval tv = {0, 0};
    static char line[256];
    static size_t n;
    FD_ZERO(&r);
    FD_SET(0, &r);
    FD_SET(pty_master, &r);
    if (select(pty_master + 1, &r, 0, 0, &tv) <= 0)
        return;
    if (FD_ISSET(pty_master, &r) && rx_q_len < sizeof rx_q) {
        uint8_t buf[256];
        size_t room = sizeof rx_q - rx_q_len, k;
        ssize_t got = read(pty_master, buf, room < sizeof buf ? room : sizeof buf);
        for (k = 0; got > 0 && k < (size_t)got; k++) {
            rx_q[(rx_q_head + rx_q_len) % sizeof rx_q] = buf[k];
            rx_q_len++;
        }
    }
    if (FD_ISSET(0, &r)) {
        char c;
        ssize_t got = read(0, &c, 1);
        if (got == 0)
            exit(0); /* stdin closed: the test is gone */
        if (got == 1) {
            if (c == '\n' || n == sizeof line - 1) {
                line[n] = 0;
                n = 0;
                command(line);
            } else {
                line[n++] = c;
            }
        }
    }
}

int main(int argc, char **argv)
{
    elf_firmware_t f;
    double speed = 1.0, t0;
    int slave, i, state;
    char name[128];
    struct termios tio;
    const char *elf, *applied_path = getenv("HOSEPRINT_SIM_APPLIED");
    uint64_t next_io = 0;

    for (i = 1; i + 1 < argc && strncmp(argv[i], "--", 2) == 0; i += 2) {
        if (strcmp(argv[i], "--speed") == 0)
            speed = atof(argv[i + 1]);
        else if (strcmp(argv[i], "--profile") == 0)
            profile_path = argv[i + 1];
        else if (strcmp(argv[i], "--applied") == 0)
            applied_path = argv[i + 1];
        else
            break;
    }
    if (i != argc - 1) {
        fprintf(stderr, "usage: hoseprint_sim [--speed X] [--profile FILE] [--applied FILE] "
                "ELF\n");
        return 2;
    }
    elf = argv[i];
    if (applied_path && *applied_path && applied_open(elf, applied_path) != 0)
        return 2;
    if (getenv("HOSEPRINT_SIM_TRACE"))
        trace_f = fopen(getenv("HOSEPRINT_SIM_TRACE"), "w");
    if (profile_path)
        profile = calloc(0x20000u, sizeof *profile);
    if (profile_path)
        slow_profile = calloc(0x20000u, sizeof *slow_profile);
    if (getenv("HOSEPRINT_SIM_SLOW_US"))
        slow_cycles = strtoull(getenv("HOSEPRINT_SIM_SLOW_US"), 0, 10) * 16u;
    if (!(speed > 0.0)) {
        fprintf(stderr, "hoseprint_sim: --speed must be > 0, got %g\n", speed);
        return 2;
    }
    memset(&f, 0, sizeof f);
    if (elf_read_firmware(elf, &f) != 0) {
        fprintf(stderr, "hoseprint_sim: cannot read %s\n", elf);
        return 2;
    }
    avr = avr_make_mcu_by_name("atmega2560");
    if (!avr)
        return 2;
    avr_init(avr);
    avr->frequency = F_CPU;
    avr->vcc = avr->avcc = avr->aref = 5000;
    avr_load_firmware(avr, &f);
    avr->log = LOG_ERROR;
    avr->data[A_MCUSR] |= 1u; /* PORF: a power-on reset (simavr leaves MCUSR 0) */
    core_reset = avr->reset;
    avr->reset = board_reset;

    if (openpty(&pty_master, &slave, name, 0, 0) != 0) {
        perror("openpty");
        return 2;
    }
    cfmakeraw(&tio);
    tcgetattr(slave, &tio);
    cfmakeraw(&tio);
    tcsetattr(slave, TCSANOW, &tio);
    fcntl(pty_master, F_SETFL, fcntl(pty_master, F_GETFL) | O_NONBLOCK);

    for (i = 0; i < NCH; i++)
        avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_IOPORT_GETIRQ('C'), i), cs_changed,
                                (void *)(intptr_t)i);
    avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_IOPORT_GETIRQ('B'), 5), step_changed, 0);
    plat_switch = -1000000000LL; /* no switch until "platform" says where */
    avr->io[IO_OF(A_SPDR)].w.c = spdr_write;
    avr->io[IO_OF(A_SPDR)].w.param = 0;
    avr->io[IO_OF(A_SPDR)].r.c = spdr_read;
    avr->io[IO_OF(A_SPDR)].r.param = 0;
    avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUTPUT),
                            uart_out, 0);
    avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_ADC_GETIRQ, ADC_IRQ_OUT_TRIGGER),
                            adc_trigger, 0);
    /* the UART's own flow-control: disable the stdio echo simavr does by default */
    {
        uint32_t fl = 0;
        avr_ioctl(avr, AVR_IOCTL_UART_GET_FLAGS('0'), &fl);
        fl &= ~AVR_UART_FLAG_STDIO;
        avr_ioctl(avr, AVR_IOCTL_UART_SET_FLAGS('0'), &fl);
    }
    set_estop(0);
    avr_cycle_timer_register(avr, PLANT_DT_CYCLES, plant_step, 0);
    avr_cycle_timer_register(avr, BYTE_CYCLES, uart_feed, 0);

    /* let the board boot (C start-up clears 4 KB of .bss, then the UART is set
     * up) before anyone can talk to it: 20 ms of simulated time */
    while (avr->cycle < F_CPU / 50u) {
        state = avr_run(avr);
        if (state == cpu_Done || state == cpu_Crashed) {
            fprintf(stderr, "hoseprint_sim: the AVR stopped while booting (state %d)\n", state);
            return 1;
        }
    }
    printf("pty %s\n", name);
    fflush(stdout);
    t0 = wall_s() - avr->cycle / (double)F_CPU / speed;
    for (;;) {
        uint32_t pc = avr->pc;
        uint64_t c0 = avr->cycle;
        run_pc = pc;
        state = avr_run(avr);
        if (state == cpu_Done || state == cpu_Crashed) {
            fprintf(stderr, "hoseprint_sim: the AVR stopped (state %d)\n", state);
            return 1;
        }
        if (profile && pc / 2u < 0x20000u)
            profile[pc / 2u] += avr->cycle - c0;
        if (slow_profile && win_n < WIN_MAX && pc / 2u < 0x20000u) {
            win_pc[win_n] = pc / 2u;
            win_cycles[win_n++] = (uint32_t)(avr->cycle - c0);
        }
        if (avr->cycle >= next_io) {
            double ahead;
            next_io = avr->cycle + F_CPU / 1000u; /* every simulated ms */
            poll_io();
            ahead = avr->cycle / (double)F_CPU / speed - (wall_s() - t0);
            if (ahead > 0.0) {
                struct timespec ts = {(time_t)ahead, (long)((ahead - floor(ahead)) * 1e9)};
                nanosleep(&ts, 0);
            }
        }
    }
}
