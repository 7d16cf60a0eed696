/* The only board-specific interface of the wmr-link firmware: a board port implements these. */
#ifndef WMR_HAL_H
#define WMR_HAL_H

#include <stdint.h>

/* One received UART byte: returns 1 and writes *byte when one is waiting, else 0. */
uint8_t hal_uart_read(uint8_t *byte);

/* Queue len bytes for transmission (the caller's buffer may be reused on return). */
void hal_uart_write(const uint8_t *data, uint8_t len);

/* Drive the motors: right and left wheel torque, signed Q5.10 [N m]. */
void hal_pwm_set(int16_t tau1_q, int16_t tau2_q);

/* Read the right and left encoder counts. */
void hal_encoder_read(int32_t *enc1, int32_t *enc2);

/* Free-running millisecond clock (wraps at 2^32). */
uint32_t hal_millis(void);

#endif
