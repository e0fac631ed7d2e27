/* Checksums of the protocol: CRC-16/CCITT-FALSE on every frame, CRC-32 (IEEE
 * 802.3, as zlib.crc32) of the accepted configuration. Bitwise, no tables:
 * 512 bytes of table would cost more flash than the few cycles it saves at
 * 250 kbaud. */
#ifndef HP_CRC_H
#define HP_CRC_H

#include <stddef.h>
#include <stdint.h>

#define HP_CRC16_INIT 0xFFFFu

/* One byte into a running CRC-16/CCITT-FALSE (poly 0x1021, no reflection). */
uint16_t hp_crc16_update(uint16_t crc, uint8_t byte);
/* CRC-16/CCITT-FALSE of a buffer (init 0xFFFF, no final XOR). */
uint16_t hp_crc16(const uint8_t *data, size_t n);
/* CRC-32/IEEE of a buffer (reflected poly 0xEDB88320, init and final XOR ~0). */
uint32_t hp_crc32(const uint8_t *data, size_t n);

#endif
