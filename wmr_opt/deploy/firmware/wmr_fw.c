/* wmr-link v1 message handler and safety state machine. */
#include "wmr_fw.h"
#include "hal.h"
#include "wmr_config.h"

static void put_u16(uint8_t *p, uint16_t v)
{
    p[0] = (uint8_t)(v & 0xFFu);
    p[1] = (uint8_t)(v >> 8);
}

static void put_u32(uint8_t *p, uint32_t v)
{
    put_u16(p, (uint16_t)(v & 0xFFFFu));
    put_u16(p + 2, (uint16_t)(v >> 16));
}

static uint32_t get_u32(const uint8_t *p)
{
    return (uint32_t)p[0] | ((uint32_t)p[1] << 8) | ((uint32_t)p[2] << 16)
           | ((uint32_t)p[3] << 24);
}

static int16_t get_i16(const uint8_t *p)
{
    uint16_t u = (uint16_t)((uint16_t)p[0] | (uint16_t)((uint16_t)p[1] << 8));
    return (u & 0x8000u) != 0u ? (int16_t)(-(int32_t)(uint16_t)(~u) - 1) : (int16_t)u;
}

static void reply(uint8_t seq, uint8_t type, const uint8_t *payload, uint8_t len)
{
    uint8_t out[WMR_MAX_FRAME];
    uint8_t n = wmr_frame_build(seq, type, payload, len, out);
    if (n != 0u) {
        hal_uart_write(out, n);
    }
}

static void ack(uint8_t seq, uint8_t type)
{
    reply(seq, WMR_ACK, &type, 1u);
}

static void fault(uint8_t seq, uint8_t type, uint8_t code)
{
    uint8_t p[2];
    p[0] = code;
    p[1] = type;
    reply(seq, WMR_FAULT, p, 2u);
}

static void motors_off(wmr_fw_t *fw)
{
    fw->target[0] = fw->target[1] = 0;
    fw->applied[0] = fw->applied[1] = 0;
    fw->clamped = 0u;
    hal_pwm_set(0, 0);
}

void wmr_fw_init(wmr_fw_t *fw, uint32_t build_id, uint32_t gain_hash)
{
    wmr_parser_init(&fw->parser);
    fw->counters.good = fw->counters.bad_crc = 0u;
    fw->counters.bad_length = fw->counters.dropped = 0u;
    fw->state = WMR_DISARMED;
    fw->build_id = build_id;
    fw->gain_hash = gain_hash;
    fw->last_cmd_ms = fw->last_slew_ms = hal_millis();
    fw->torque_limit = (int16_t)WMR_TORQUE_LIMIT_Q;
    fw->slew_limit = (int16_t)WMR_SLEW_LIMIT_Q;
    motors_off(fw);
}

uint8_t wmr_fw_flags(const wmr_fw_t *fw)
{
    uint8_t f = 0u;
    if (fw->state == WMR_ARMED) {
        f |= WMR_FLAG_ARMED;
    } else if (fw->state == WMR_TRIPPED) {
        f |= WMR_FLAG_TRIPPED;
    } else if (fw->state == WMR_ESTOPPED) {
        f |= WMR_FLAG_ESTOP;
    }
    if (fw->clamped != 0u || fw->applied[0] != fw->target[0]
        || fw->applied[1] != fw->target[1]) {
        f |= WMR_FLAG_SATURATED;
    }
    return f;
}

static int16_t clamp(int16_t v, int16_t limit, uint8_t *clamped)
{
    if (v > limit) {
        *clamped = 1u;
        return limit;
    }
    if (v < (int16_t)-limit) {
        *clamped = 1u;
        return (int16_t)-limit;
    }
    return v;
}

/* Move the applied torques towards the target by at most slew_limit per elapsed ms
 * (at least one ms's worth, so a command takes effect at once). */
static void slew(wmr_fw_t *fw, uint32_t now)
{
    uint32_t dt = now - fw->last_slew_ms;
    int32_t step;
    uint8_t i;
    if (dt == 0u) {
        dt = 1u;
    }
    if (dt > 64u) {
        dt = 64u;
    }
    step = (int32_t)fw->slew_limit * (int32_t)dt;
    fw->last_slew_ms = now;
    for (i = 0u; i < 2u; ++i) {
        int32_t delta = (int32_t)fw->target[i] - (int32_t)fw->applied[i];
        if (delta > step) {
            delta = step;
        } else if (delta < -step) {
            delta = -step;
        }
        fw->applied[i] = (int16_t)((int32_t)fw->applied[i] + delta);
    }
    hal_pwm_set(fw->applied[0], fw->applied[1]);
}

static void send_status(wmr_fw_t *fw, uint8_t seq)
{
    uint8_t p[17];
    int32_t enc[2];
    hal_encoder_read(&enc[0], &enc[1]);
    p[0] = wmr_fw_flags(fw);
    put_u16(p + 1, (uint16_t)fw->applied[0]);
    put_u16(p + 3, (uint16_t)fw->applied[1]);
    put_u32(p + 5, (uint32_t)enc[0]);
    put_u32(p + 9, (uint32_t)enc[1]);
    put_u32(p + 13, hal_millis());
    reply(seq, WMR_STATUS, p, 17u);
}

static void on_torque(wmr_fw_t *fw, uint8_t seq, const uint8_t *payload)
{
    if (fw->state == WMR_ARMED) {
        uint32_t now = hal_millis();
        fw->clamped = 0u;
        fw->target[0] = clamp(get_i16(payload), fw->torque_limit, &fw->clamped);
        fw->target[1] = clamp(get_i16(payload + 2), fw->torque_limit, &fw->clamped);
        fw->last_cmd_ms = now;
        slew(fw, now);
    }
    send_status(fw, seq);
}

static void on_param(wmr_fw_t *fw, uint8_t seq, uint8_t type, const uint8_t *payload)
{
    uint8_t id = payload[0];
    int32_t value;
    uint8_t p[5];
    if (type == WMR_PARAM_GET) {
        if (id == WMR_PARAM_TORQUE_LIMIT) {
            value = fw->torque_limit;
        } else if (id == WMR_PARAM_SLEW_LIMIT) {
            value = fw->slew_limit;
        } else if (id == WMR_PARAM_WATCHDOG) {
            value = (int32_t)WMR_WATCHDOG_MS;
        } else {
            fault(seq, type, WMR_FAULT_BAD_PARAM);
            return;
        }
        p[0] = id;
        put_u32(p + 1, (uint32_t)value);
        reply(seq, WMR_PARAM_GET, p, 5u);
        return;
    }
    value = (int32_t)get_u32(payload + 1);
    if (fw->state == WMR_ARMED) {
        fault(seq, type, WMR_FAULT_BAD_STATE);
    } else if (id == WMR_PARAM_WATCHDOG) {
        fault(seq, type, WMR_FAULT_READ_ONLY);
    } else if ((id != WMR_PARAM_TORQUE_LIMIT && id != WMR_PARAM_SLEW_LIMIT)
               || value <= 0 || value > 32767) {
        fault(seq, type, WMR_FAULT_BAD_PARAM);
    } else {
        if (id == WMR_PARAM_TORQUE_LIMIT) {
            fw->torque_limit = (int16_t)value;
        } else {
            fw->slew_limit = (int16_t)value;
        }
        ack(seq, type);
    }
}

static void on_state(wmr_fw_t *fw, uint8_t seq, uint8_t type)
{
    if (type == WMR_ARM) {
        if (fw->state != WMR_DISARMED) {
            fault(seq, type, WMR_FAULT_BAD_STATE);
            return;
        }
        fw->state = WMR_ARMED;
        fw->last_cmd_ms = fw->last_slew_ms = hal_millis();
        motors_off(fw);
    } else if (type == WMR_DISARM) {
        if (fw->state == WMR_ARMED) {
            fw->state = WMR_DISARMED;
        }
        motors_off(fw);
    } else if (type == WMR_ESTOP) {
        fw->state = WMR_ESTOPPED;
        motors_off(fw);
    } else { /* CLEAR_FAULT */
        if (fw->state == WMR_ARMED) {
            fault(seq, type, WMR_FAULT_BAD_STATE);
            return;
        }
        fw->state = WMR_DISARMED;
    }
    ack(seq, type);
}

/* Expected payload length of a request type; -1 for a type the board does not accept. */
static int8_t request_length(uint8_t type)
{
    switch (type) {
    case WMR_HELLO: case WMR_STATUS: case WMR_ARM: case WMR_DISARM: case WMR_ESTOP:
    case WMR_CLEAR_FAULT: case WMR_STATS:
        return 0;
    case WMR_TORQUE_CMD:
        return 4;
    case WMR_PARAM_SET:
        return 5;
    case WMR_PARAM_GET:
        return 1;
    default:
        return -1;
    }
}

static void handle(wmr_fw_t *fw, uint8_t seq, uint8_t type, const uint8_t *payload,
                   uint8_t len)
{
    uint8_t p[16];
    if (request_length(type) != (int8_t)len) {
        ++fw->counters.dropped;
        return;
    }
    if (type == WMR_TORQUE_CMD) {
        on_torque(fw, seq, payload);
    } else if (type == WMR_STATUS) {
        send_status(fw, seq);
    } else if (type == WMR_HELLO) {
        p[0] = (uint8_t)WMR_PROTOCOL_VERSION;
        put_u32(p + 1, fw->build_id);
        put_u32(p + 5, fw->gain_hash);
        p[9] = wmr_fw_flags(fw);
        reply(seq, WMR_HELLO, p, 10u);
    } else if (type == WMR_STATS) {
        put_u32(p, fw->counters.good);
        put_u32(p + 4, fw->counters.bad_crc);
        put_u32(p + 8, fw->counters.bad_length);
        put_u32(p + 12, fw->counters.dropped);
        reply(seq, WMR_STATS, p, 16u);
    } else if (type == WMR_PARAM_SET || type == WMR_PARAM_GET) {
        on_param(fw, seq, type, payload);
    } else {
        on_state(fw, seq, type);
    }
}

void wmr_fw_poll(wmr_fw_t *fw)
{
    uint8_t byte;
    uint8_t seq;
    uint8_t type;
    uint8_t len;
    uint8_t payload[WMR_MAX_PAYLOAD];
    uint32_t now;
    while (hal_uart_read(&byte) != 0u) {
        if (wmr_parser_feed(&fw->parser, byte, &fw->counters, &seq, &type, payload, &len)) {
            handle(fw, seq, type, payload, len);
        }
    }
    now = hal_millis();
    if (fw->state == WMR_ARMED) {
        if ((uint32_t)(now - fw->last_cmd_ms) >= (uint32_t)WMR_WATCHDOG_MS) {
            fw->state = WMR_TRIPPED;
            motors_off(fw);
        } else if (now != fw->last_slew_ms) {
            slew(fw, now);
        }
    }
}
