/*
 * fake_hal.h - the HAL of the unit tests: every function of hal.h against a
 * plain struct the test sets and inspects.
 *
 * Inputs the test sets: encoder counter registers, currents, battery voltage.
 * Outputs it inspects: the last PWM duty per side, the CAN frames sent (a
 * log it can clear), call counters, the NVM bytes, the ESTOP filter's ids
 * (a test routes a frame with one of them to fw_can_estop_isr(), as the
 * filter bank would: fake_hal_can_is_estop()).
 * Faults it can inject (the nanopb io_errors / SQLite fault-VFS idea):
 *   - NVM writes fail after N more bytes: the first N bytes land in order,
 *     then the write that crosses the budget returns false; every later write
 *     returns false and writes nothing (the power is gone) until the test
 *     calls fake_hal_nvm_fail_never();
 *   - NVM reads fail (return false);
 *   - CAN transmit mailboxes full (hal_can_send returns false, nothing logged);
 *   - the CAN controller's error state (can_error_state; bus-off fails every send).
 */
#ifndef DDRIVE_FAKE_HAL_H
#define DDRIVE_FAKE_HAL_H

#include <stdbool.h>
#include <stdint.h>

#include "hal.h"

#define FAKE_HAL_NVM_SIZE 1024u     /* bytes of NVM */
#define FAKE_HAL_NVM_ERASED 0xFFu   /* an erased (never written) byte */
#define FAKE_HAL_CAN_LOG_MAX 256u   /* frames kept in the send log */
#define FAKE_HAL_BATTERY_MV 12000u  /* battery after fake_hal_init: the default robot's 12 V */

struct hal {
    /* inputs */
    uint16_t encoder[HAL_SIDE_COUNT];       /* quadrature counter registers */
    int32_t current_ma[HAL_SIDE_COUNT];     /* motor current readings, mA */
    uint32_t battery_mv;                    /* battery reading, mV */

    /* PWM */
    int16_t pwm_duty_q15[HAL_SIDE_COUNT];   /* last duty set per side, Q0.15 */
    uint32_t pwm_set_calls[HAL_SIDE_COUNT]; /* hal_pwm_set calls per side */

    /* CAN transmit */
    hal_can_frame_t can_log[FAKE_HAL_CAN_LOG_MAX]; /* frames sent, oldest first */
    uint32_t can_log_count;                 /* frames in can_log */
    uint32_t can_log_lost;                  /* frames sent while can_log was full (accepted, not kept) */
    uint32_t can_send_calls;                /* hal_can_send calls, accepted or not */
    bool can_tx_full;                       /* true: hal_can_send returns false */
    hal_can_error_state_t can_error_state;  /* what hal_can_error_state reports; BUS_OFF also fails sends */

    /* CAN receive filter */
    uint16_t estop_id[2];                   /* ids of hal_can_estop_filter's last call */
    uint32_t estop_filter_calls;            /* hal_can_estop_filter calls */

    /* NVM */
    uint8_t nvm[FAKE_HAL_NVM_SIZE];         /* the store's bytes */
    uint32_t nvm_size;                      /* what hal_nvm_size reports (<= FAKE_HAL_NVM_SIZE) */
    bool nvm_fail_armed;                    /* writes are on a byte budget */
    uint32_t nvm_write_budget;              /* bytes that may still land while armed */
    bool nvm_read_fail;                     /* true: hal_nvm_read returns false */
    uint32_t nvm_bytes_written;             /* bytes that landed, total */
    uint32_t nvm_write_calls;               /* hal_nvm_write calls */
    uint32_t nvm_read_calls;                /* hal_nvm_read calls */

    /* other call counters */
    uint32_t encoder_read_calls;            /* hal_encoder_read calls */
    uint32_t current_read_calls;            /* hal_current_read_ma calls */
    uint32_t battery_read_calls;            /* hal_battery_read_mv calls */
};

/* Everything to zero, then: battery FAKE_HAL_BATTERY_MV, NVM all erased
 * (FAKE_HAL_NVM_ERASED) and FAKE_HAL_NVM_SIZE bytes, no faults armed. */
void fake_hal_init(hal_t *hal);

/* Forget the frames sent (log, count, lost) and the send call counter. */
void fake_hal_can_clear(hal_t *hal);

/* Last frame sent, or NULL if the log is empty. */
const hal_can_frame_t *fake_hal_can_last(const hal_t *hal);

/* True when the ESTOP filter routes id to the ESTOP FIFO (hal_can_estop_filter
 * has been called and id is one of its two ids). */
bool fake_hal_can_is_estop(const hal_t *hal, uint16_t id);

/* From now on let only n more NVM bytes land: see the top of this file. */
void fake_hal_nvm_fail_after(hal_t *hal, uint32_t n_bytes);

/* Writes succeed again (power back). */
void fake_hal_nvm_fail_never(hal_t *hal);

#endif /* DDRIVE_FAKE_HAL_H */
