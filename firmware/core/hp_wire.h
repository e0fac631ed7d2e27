/* Little-endian field access (docs/protocol.md: all multi-byte fields are
 * little-endian). Byte by byte so it is independent of the CPU's endianness
 * and alignment. */
#ifndef HP_WIRE_H
#define HP_WIRE_H

#include <stdint.h>

static inline uint16_t hp_get_u16(const uint8_t *p)
{
    return (uint16_t)((uint16_t)p[0] | ((uint16_t)p[1] << 8));
}

static inline uint32_t hp_get_u32(const uint8_t *p)
{
    return (uint32_t)p[0] | ((uint32_t)p[1] << 8) | ((uint32_t)p[2] << 16) |
           ((uint32_t)p[3] << 24);
}

static inline int32_t hp_get_i32(const uint8_t *p)
{
    uint32_t u = hp_get_u32(p);
    /* two's complement without relying on an implementation-defined cast */
    return (u & 0x80000000ul) ? -(int32_t)(~u) - 1 : (int32_t)u;
}

static inline uint8_t *hp_put_u8(uint8_t *p, uint8_t v)
{
    p[0] = v;
    return p + 1;
}

static inline uint8_t *hp_put_u16(uint8_t *p, uint16_t v)
{
    p[0] = (uint8_t)(v & 0xFFu);
    p[1] = (uint8_t)(v >> 8);
    return p + 2;
}

static inline uint8_t *hp_put_u32(uint8_t *p, uint32_t v)
{
    p[0] = (uint8_t)(v & 0xFFu);
    p[1] = (uint8_t)((v >> 8) & 0xFFu);
    p[2] = (uint8_t)((v >> 16) & 0xFFu);
    p[3] = (uint8_t)(v >> 24);
    return p + 4;
}

static inline uint8_t *hp_put_i32(uint8_t *p, int32_t v)
{
    return hp_put_u32(p, (uint32_t)v);
}

#endif
