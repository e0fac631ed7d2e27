#include "crc.h"

uint16_t hp_crc16_update(uint16_t crc, uint8_t byte)
{
    uint8_t i;
    crc ^= (uint16_t)((uint16_t)byte << 8);
    for (i = 0; i < 8; i++)
        crc = (crc & 0x8000u) ? (uint16_t)((crc << 1) ^ 0x1021u) : (uint16_t)(crc << 1);
    return crc;
}

uint16_t hp_crc16(const uint8_t *data, size_t n)
{
    uint16_t crc = HP_CRC16_INIT;
    while (n--)
        crc = hp_crc16_update(crc, *data++);
    return crc;
}

uint32_t hp_crc32(const uint8_t *data, size_t n)
{
    uint32_t crc = 0xFFFFFFFFul;
    uint8_t i;
    while (n--) {
        crc ^= *data++;
        for (i = 0; i < 8; i++)
            crc = (crc & 1u) ? (crc >> 1) ^ 0xEDB88320ul : crc >> 1;
    }
    return ~crc;
}
