/* wmr-link v1 framing: COBS(seq | type | payload | crc16le) 0x00, at most 64 bytes on the wire. */
#ifndef WMR_FRAME_H
#define WMR_FRAME_H

#include <stdint.h>

#define WMR_MAX_FRAME 64u                    /* encoded, delimiter included */
#define WMR_MAX_BODY (WMR_MAX_FRAME - 2u)    /* seq, type, payload, crc */
#define WMR_MIN_BODY 4u
#define WMR_MAX_PAYLOAD (WMR_MAX_BODY - WMR_MIN_BODY)

typedef struct {
    uint32_t good;       /* frames accepted */
    uint32_t bad_crc;    /* CRC mismatch */
    uint32_t bad_length; /* COBS error, body < 4 bytes, or > 64 bytes on the wire */
    uint32_t dropped;    /* accepted but not acted on (unknown type, wrong payload length) */
} wmr_counters_t;

typedef struct {
    uint8_t buf[WMR_MAX_FRAME - 1u]; /* encoded bytes of the frame being received */
    uint8_t len;
    uint8_t overflow; /* 1: discarding up to the next delimiter */
} wmr_parser_t;

void wmr_parser_init(wmr_parser_t *p);

/* Feed one received byte. Returns 1 when it completes a valid frame: seq, type, the payload
 * (copied into payload, WMR_MAX_PAYLOAD bytes of room) and its length are written. Every
 * rejected frame is counted in c. */
uint8_t wmr_parser_feed(wmr_parser_t *p, uint8_t byte, wmr_counters_t *c, uint8_t *seq,
                        uint8_t *type, uint8_t *payload, uint8_t *payload_len);

/* Build the wire bytes of a frame into out (WMR_MAX_FRAME bytes of room); returns the length
 * (delimiter included), or 0 when the payload is too long. */
uint8_t wmr_frame_build(uint8_t seq, uint8_t type, const uint8_t *payload, uint8_t len,
                        uint8_t *out);

#endif
