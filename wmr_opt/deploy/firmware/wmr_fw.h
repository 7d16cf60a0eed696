/* wmr-link v1 firmware: message handler, disarmed/armed/tripped/e-stop state machine,
 * torque clamp and slew limit, 100 ms watchdog. No dynamic memory, no floating point. */
#ifndef WMR_FW_H
#define WMR_FW_H

#include <stdint.h>
#include "frame.h"

enum { WMR_HELLO = 0x01, WMR_STATUS = 0x02, WMR_ACK = 0x06, WMR_TORQUE_CMD = 0x10,
       WMR_ARM = 0x11, WMR_DISARM = 0x12, WMR_ESTOP = 0x13, WMR_CLEAR_FAULT = 0x14,
       WMR_PARAM_SET = 0x20, WMR_PARAM_GET = 0x21, WMR_STATS = 0x30, WMR_FAULT = 0x7F };

enum { WMR_FLAG_ARMED = 0x01, WMR_FLAG_TRIPPED = 0x02, WMR_FLAG_SATURATED = 0x04,
       WMR_FLAG_ESTOP = 0x08 };

enum { WMR_PARAM_TORQUE_LIMIT = 0x01, WMR_PARAM_SLEW_LIMIT = 0x02, WMR_PARAM_WATCHDOG = 0x03 };

enum { WMR_FAULT_BAD_STATE = 0x01, WMR_FAULT_BAD_PARAM = 0x02, WMR_FAULT_READ_ONLY = 0x03 };

typedef enum { WMR_DISARMED = 0, WMR_ARMED = 1, WMR_TRIPPED = 2, WMR_ESTOPPED = 3 } wmr_state_t;

typedef struct {
    wmr_parser_t parser;
    wmr_counters_t counters;
    wmr_state_t state;
    uint32_t build_id;
    uint32_t gain_hash;
    uint32_t last_cmd_ms;   /* last valid TORQUE_CMD (or ARM) */
    uint32_t last_slew_ms;  /* last slew update */
    int16_t target[2];      /* clamped command, Q5.10 */
    int16_t applied[2];     /* what the motors get, Q5.10 */
    int16_t torque_limit;   /* Q5.10 */
    int16_t slew_limit;     /* Q5.10 per ms */
    uint8_t clamped;        /* the last command exceeded the torque limit */
} wmr_fw_t;

/* Power-on state: disarmed, motors at zero, counters cleared. */
void wmr_fw_init(wmr_fw_t *fw, uint32_t build_id, uint32_t gain_hash);

/* Call from the main loop at least once per ms: drains the UART, answers every frame,
 * runs the watchdog and the slew limit, and drives the motors. */
void wmr_fw_poll(wmr_fw_t *fw);

/* State flags as reported by HELLO and STATUS. */
uint8_t wmr_fw_flags(const wmr_fw_t *fw);

#endif
