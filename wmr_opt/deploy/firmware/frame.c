/* Incremental frame parser with resynchronisation at the next delimiter. */
#include "frame.h"
#include "cobs.h"
#include "crc16.h"

void wmr_parser_init(wmr_parser_t *p)
{
    p->len = 0u;
    p->overflow = 0u;
}

static uint8_t finish(wmr_parser_t *p, wmr_counters_t *c, uint8_t *seq, uint8_t *type,
                      uint8_t *payload, uint8_t *payload_len)
{
    uint8_t body[WMR_MAX_FRAME];
    int16_t n;
    uint16_t crc;
    uint8_t i;
    uint8_t len = p->len;
    uint8_t overflow = p->overflow;
    p->len = 0u;
    p->overflow = 0u;
    if (overflow != 0u) {
        ++c->bad_length;
        return 0u;
    }
    if (len == 0u) {
        return 0u; /* empty frame: a sender's flush delimiter */
    }
    n = wmr_cobs_decode(p->buf, len, body, (uint16_t)sizeof body);
    if (n < (int16_t)WMR_MIN_BODY) {
        ++c->bad_length;
        return 0u;
    }
    crc = (uint16_t)((uint16_t)body[n - 2] | (uint16_t)((uint16_t)body[n - 1] << 8));
    if (wmr_crc16(body, (uint16_t)(n - 2), WMR_CRC16_INIT) != crc) {
        ++c->bad_crc;
        return 0u;
    }
    ++c->good;
    *seq = body[0];
    *type = body[1];
    *payload_len = (uint8_t)(n - (int16_t)WMR_MIN_BODY);
    for (i = 0u; i < *payload_len; ++i) {
        payload[i] = body[2u + i];
    }
    return 1u;
}

uint8_t wmr_parser_feed(wmr_parser_t *p, uint8_t byte, wmr_counters_t *c, uint8_t *seq,
                        uint8_t *type, uint8_t *payload, uint8_t *payload_len)
{
    if (byte == 0u) {
        return finish(p, c, seq, type, payload, payload_len);
    }
    if (p->overflow != 0u) {
        return 0u;
    }
    if (p->len >= (uint8_t)sizeof p->buf) {
        p->overflow = 1u;
        p->len = 0u;
        return 0u;
    }
    p->buf[p->len++] = byte;
    return 0u;
}

uint8_t wmr_frame_build(uint8_t seq, uint8_t type, const uint8_t *payload, uint8_t len,
                        uint8_t *out)
{
    uint8_t body[WMR_MAX_BODY];
    uint16_t crc;
    uint16_t n;
    uint8_t i;
    if (len > WMR_MAX_PAYLOAD) {
        return 0u;
    }
    body[0] = seq;
    body[1] = type;
    for (i = 0u; i < len; ++i) {
        body[2u + i] = payload[i];
    }
    crc = wmr_crc16(body, (uint16_t)(2u + len), WMR_CRC16_INIT);
    body[2u + len] = (uint8_t)(crc & 0xFFu);
    body[3u + len] = (uint8_t)(crc >> 8);
    n = wmr_cobs_encode(body, (uint16_t)(WMR_MIN_BODY + len), out);
    out[n] = 0u;
    return (uint8_t)(n + 1u);
}
