/* Host implementation of hal.h for the emulator and the tests: byte queues, a settable
 * ms clock and encoders, the last PWM command. Loaded through ctypes as a shared library,
 * it exports host_* functions around one static firmware instance. */
#include <stdint.h>
#include "hal.h"
#include "wmr_fw.h"

#define HOST_RX_CAP 4096u
#define HOST_TX_CAP 4096u

static uint8_t rx_buf[HOST_RX_CAP];
static uint32_t rx_head;
static uint32_t rx_tail;
static uint8_t tx_buf[HOST_TX_CAP];
static uint32_t tx_len;
static uint32_t tx_overrun;
static uint32_t clock_ms;
static int32_t encoders[2];
static int16_t pwm[2];
static wmr_fw_t fw;

uint8_t hal_uart_read(uint8_t *byte)
{
    if (rx_head == rx_tail) {
        return 0u;
    }
    *byte = rx_buf[rx_tail];
    rx_tail = (rx_tail + 1u) % HOST_RX_CAP;
    return 1u;
}

void hal_uart_write(const uint8_t *data, uint8_t len)
{
    uint8_t i;
    for (i = 0u; i < len; ++i) {
        if (tx_len < HOST_TX_CAP) {
            tx_buf[tx_len++] = data[i];
        } else {
            ++tx_overrun;
        }
    }
}

void hal_pwm_set(int16_t tau1_q, int16_t tau2_q)
{
    pwm[0] = tau1_q;
    pwm[1] = tau2_q;
}

void hal_encoder_read(int32_t *enc1, int32_t *enc2)
{
    *enc1 = encoders[0];
    *enc2 = encoders[1];
}

uint32_t hal_millis(void)
{
    return clock_ms;
}

/* Power-on reset of the board at clock ms, with the given identity. */
void host_reset(uint32_t ms, uint32_t build_id, uint32_t gain_hash)
{
    rx_head = rx_tail = tx_len = tx_overrun = 0u;
    clock_ms = ms;
    encoders[0] = encoders[1] = 0;
    wmr_fw_init(&fw, build_id, gain_hash);
}

/* Queue received bytes; returns how many fit (the rest must be pushed after a poll). */
uint32_t host_rx_push(const uint8_t *data, uint32_t len)
{
    uint32_t i;
    for (i = 0u; i < len; ++i) {
        uint32_t next = (rx_head + 1u) % HOST_RX_CAP;
        if (next == rx_tail) {
            break;
        }
        rx_buf[rx_head] = data[i];
        rx_head = next;
    }
    return i;
}

/* Move up to cap transmitted bytes to out; returns the count. */
uint32_t host_tx_take(uint8_t *out, uint32_t cap)
{
    uint32_t n = tx_len < cap ? tx_len : cap;
    uint32_t i;
    for (i = 0u; i < n; ++i) {
        out[i] = tx_buf[i];
    }
    for (i = n; i < tx_len; ++i) {
        tx_buf[i - n] = tx_buf[i];
    }
    tx_len -= n;
    return n;
}

void host_set_millis(uint32_t ms)
{
    clock_ms = ms;
}

void host_set_encoders(int32_t enc1, int32_t enc2)
{
    encoders[0] = enc1;
    encoders[1] = enc2;
}

void host_get_pwm(int16_t *out)
{
    out[0] = pwm[0];
    out[1] = pwm[1];
}

void host_poll(void)
{
    wmr_fw_poll(&fw);
}

uint8_t host_state(void)
{
    return (uint8_t)fw.state;
}

uint8_t host_flags(void)
{
    return wmr_fw_flags(&fw);
}

void host_counters(uint32_t *out)
{
    out[0] = fw.counters.good;
    out[1] = fw.counters.bad_crc;
    out[2] = fw.counters.bad_length;
    out[3] = fw.counters.dropped;
    out[4] = tx_overrun;
}
