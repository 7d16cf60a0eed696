/* CRC-16/CCITT-FALSE for wmr-link v1: poly 0x1021, init 0xFFFF, no reflection, no final xor.
 * Check value: 0x29B1 for the ASCII bytes "123456789". */
#ifndef WMR_CRC16_H
#define WMR_CRC16_H

#include <stdint.h>

#define WMR_CRC16_INIT 0xFFFFu

/* CRC of len bytes at data, continuing from crc (WMR_CRC16_INIT to start). */
uint16_t wmr_crc16(const uint8_t *data, uint16_t len, uint16_t crc);

#endif
