/*
 * hal.h - the firmware's only door to the outside world.
 *
 * A small link-time interface: the firmware calls these functions, and exactly
 * one implementation is linked in (sim/hal_sim.c for the simulator,
 * tests/unit/fake_hal.c for unit tests, a board file on real hardware).
 * `hal_t` is opaque: each implementation defines `struct hal` itself, and the
 * firmware only passes the pointer it was given at init back in. No function
 * here reads a clock: time is handed to the firmware's step by its caller.
 *
 * Unless said otherwise a function is called from the control step (thread
 * context), never from interrupt context.
 */
#ifndef DDRIVE_HAL_H
#define DDRIVE_HAL_H

#include <stdbool.h>
#include <stdint.h>

typedef struct hal hal_t; /* defined by the implementation */

typedef enum {
    HAL_SIDE_LEFT = 0,
    HAL_SIDE_RIGHT = 1,
    HAL_SIDE_COUNT = 2
} hal_side_t;

/* A classic CAN 2.0A frame. */
typedef struct {
    uint16_t id;      /* 11-bit identifier */
    uint8_t dlc;      /* 0..8 */
    uint8_t data[8];  /* payload; bytes past dlc are unspecified */
} hal_can_frame_t;

#define HAL_PWM_DUTY_MAX_Q15 32767 /* |duty| <= 1.0 in Q0.15 */

/* Quadrature counter register of one motor encoder: a free-running 16-bit
 * timer counting motor-shaft quadrature edges, up when the wheel rolls forward.
 * It wraps modulo 2^16; take wrap-safe differences with (int16_t)(now - prev). */
uint16_t hal_encoder_read(hal_t *hal, hal_side_t side);

/* Set one H-bridge's averaged PWM duty, Q0.15 in [-32767, 32767]; positive
 * drives the wheel forward. Motor voltage = duty x battery voltage. Takes effect
 * when the step returns (the simulator samples it once per control period). */
void hal_pwm_set(hal_t *hal, hal_side_t side, int16_t duty_q15);

/* A current reading beyond the sense range: the sense saturated (a short, or a
 * current the board cannot measure), so at least the range's end flows. Above
 * every over-current trip (safety.h: at most 30 A), so it always trips. */
#define HAL_CURRENT_OVER_RANGE_MA 1000000

/* Motor current of one side in mA (signed: positive when driving forward),
 * as the current-sense ADC reads it, already scaled by the board's calibration;
 * +-HAL_CURRENT_OVER_RANGE_MA when the sense is at the end of its range. */
int32_t hal_current_read_ma(hal_t *hal, hal_side_t side);

/* Battery voltage in mV as the divider ADC reads it. */
uint32_t hal_battery_read_mv(hal_t *hal);

/* Queue one frame for transmission. Returns false (frame dropped) when the
 * transmit mailboxes are full or the controller is bus-off; never blocks. */
__attribute__((warn_unused_result))
bool hal_can_send(hal_t *hal, const hal_can_frame_t *frame);

/* The CAN controller's fault confinement state (ISO 11898-1 §12.1.4), from
 * its error counters: error-active (TEC and REC <= 127), error-passive (one
 * above 127), bus-off (TEC > 255: the controller neither sends nor receives).
 * A bus-off controller recovers by itself after 128 occurrences of 11
 * consecutive recessive bits (2.8 ms at 500 kbit/s on an idle bus), then
 * reads error-active again. */
typedef enum {
    HAL_CAN_ERROR_ACTIVE = 0,
    HAL_CAN_ERROR_PASSIVE = 1,
    HAL_CAN_BUS_OFF = 2
} hal_can_error_state_t;

hal_can_error_state_t hal_can_error_state(hal_t *hal);

/* Size in bytes of the parameter store (NVM). */
uint32_t hal_nvm_size(hal_t *hal);

/* Read len bytes at addr of the NVM into buf. Returns false on an I/O error or
 * when addr+len exceeds hal_nvm_size(); buf is then unspecified. */
__attribute__((warn_unused_result))
bool hal_nvm_read(hal_t *hal, uint32_t addr, void *buf, uint32_t len);

/* Write len bytes of buf to the NVM at addr, in order, byte by byte. Returns
 * false on failure, in which case any prefix of the bytes may have been written
 * (a torn write, as on power loss). */
__attribute__((warn_unused_result))
bool hal_nvm_write(hal_t *hal, uint32_t addr, const void *buf, uint32_t len);

/* Set up the receive filter bank (called by fw_init, before frames may arrive;
 * again at each fw_init): classic data frames with id estop_a or estop_b, any
 * DLC, go to a receive FIFO of their own, whose interrupt calls
 * fw_can_estop_isr() (fw.h) for each; they never reach fw_can_rx_isr(), so
 * they never wait behind, nor are dropped with, ordinary frames. */
void hal_can_estop_filter(hal_t *hal, uint16_t estop_a, uint16_t estop_b);

/*
 * The receive direction is the other way round: the HAL's CAN receive
 * interrupt calls the firmware's fw_can_rx_isr() (firmware/include/fw.h) for
 * each received frame; the firmware queues it and drains the queue in its step.
 * The ESTOP FIFO's interrupt calls fw_can_estop_isr() instead (see above).
 */

#endif /* DDRIVE_HAL_H */
