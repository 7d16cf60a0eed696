/* COBS encoder and decoder, no dynamic memory. */
#include "cobs.h"

uint16_t wmr_cobs_encode(const uint8_t *in, uint16_t len, uint8_t *out)
{
    uint16_t code_at = 0u;
    uint16_t n = 1u;
    uint8_t code = 1u;
    uint16_t i;
    for (i = 0u; i < len; ++i) {
        if (in[i] == 0u) {
            out[code_at] = code;
            code_at = n++;
            code = 1u;
            continue;
        }
        out[n++] = in[i];
        ++code;
        if (code == 0xFFu) {
            out[code_at] = code;
            code_at = n++;
            code = 1u;
        }
    }
    out[code_at] = code;
    return n;
}

int16_t wmr_cobs_decode(const uint8_t *in, uint16_t len, uint8_t *out, uint16_t cap)
{
    uint16_t i = 0u;
    uint16_t n = 0u;
    while (i < len) {
        uint8_t code = in[i];
        uint16_t end;
        uint16_t j;
        if (code == 0u) {
            return -1;
        }
        end = (uint16_t)(i + code);
        if (end > len) {
            return -1;
        }
        for (j = (uint16_t)(i + 1u); j < end; ++j) {
            if (in[j] == 0u || n >= cap) {
                return -1;
            }
            out[n++] = in[j];
        }
        i = end;
        if (code != 0xFFu && i < len) {
            if (n >= cap) {
                return -1;
            }
            out[n++] = 0u;
        }
    }
    return (int16_t)n;
}
