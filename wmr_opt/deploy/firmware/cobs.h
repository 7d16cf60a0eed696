/* Consistent Overhead Byte Stuffing (no delimiter is written or expected). */
#ifndef WMR_COBS_H
#define WMR_COBS_H

#include <stdint.h>

/* Encode len bytes of in into out (room for len + 1 + len / 254 bytes); returns the length. */
uint16_t wmr_cobs_encode(const uint8_t *in, uint16_t len, uint8_t *out);

/* Decode len bytes of in into out (cap bytes of room); returns the length, or -1 when the
 * input holds a zero, a code runs past its end, or the output does not fit. */
int16_t wmr_cobs_decode(const uint8_t *in, uint16_t len, uint8_t *out, uint16_t cap);

#endif
