/*
 * fw.h - the firmware as a whole: one instance, owned by its caller (the
 * simulator's main loop, or the board's main()), stepped at 1 kHz on a time
 * base handed to it.
 *
 * The struct fw_t is defined here (complete, so the caller can own it without a
 * heap); its fields are private to firmware/src/fw.c.
 */
#ifndef DDRIVE_FW_H
#define DDRIVE_FW_H

#include <stdbool.h>
#include <stdint.h>

#include "hal.h"

#define FW_STEP_PERIOD_US 1000u /* the control step runs at 1 kHz */

/* struct fw (fw_t) is completed below once the modules exist (issue 5). */
typedef struct fw fw_t;

/* Initialise the firmware: load parameters from NVM (defaults and
 * NVM_DEFAULTS when the store is empty or corrupt), state BOOT -> IDLE,
 * motors off. now_us is the current time, a free-running 32-bit microsecond
 * counter (wraps every 71.6 min). */
void fw_init(fw_t *fw, hal_t *hal, uint32_t now_us);

/* One control step, to be called every FW_STEP_PERIOD_US: read encoders,
 * currents and battery; drain the CAN receive queue; run the state machine,
 * watchdog, fault checks, wheel control and odometry; set the PWM duty; send
 * the telemetry that is due. Never reads a clock: now_us is all it knows. */
void fw_step(fw_t *fw, uint32_t now_us);

/* Called by the HAL's CAN receive interrupt for each received frame: queue it
 * for the next step. Safe in interrupt context against a concurrent fw_step
 * (single producer, single consumer). A full queue drops the frame and raises
 * RX_OVERRUN at the next heartbeat. */
void fw_can_rx_isr(fw_t *fw, const hal_can_frame_t *frame);

#endif /* DDRIVE_FW_H */
