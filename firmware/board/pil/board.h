/*
 * board.h - the PIL board (docs/pil.md): the firmware's image in QEMU
 * (mps2-an386, Cortex-M4; microbit, Cortex-M0), its HAL answered by ddrive-sim
 * over a semihosting channel (pil_proto.h) instead of peripheral registers.
 *
 * struct hal (hal.h's opaque hal_t) is defined here so main.c can own the one
 * instance. Only the PIL board's files include this header.
 */
#ifndef DDRIVE_PIL_BOARD_H
#define DDRIVE_PIL_BOARD_H

#include <stdbool.h>
#include <stdint.h>

#include "hal.h"
#include "pil_proto.h"

struct hal {
    pil_step_t in;                         /* this step's sensor readings and modes */
    int16_t duty_q15[HAL_SIDE_COUNT];      /* last hal_pwm_set of each side */
    uint8_t can_state;                     /* hal_can_error_state now */
    uint32_t tx_count;                     /* frames in tx, PIL_TX_BATCH */
    hal_can_frame_t tx[PIL_TX_BATCH_MAX];  /* sent, not yet handed over */
};

/* ---- the channel (chan.c): semihosting on the two pipes of pil_proto.h */

/* Open the pipes; false when semihosting or the pipes are missing. */
bool chan_open(void);
/* Append one message to the output (flushing first when it would not fit). */
void chan_put(uint16_t type, const void *a, uint32_t alen, const void *b, uint32_t blen);
/* Write out what chan_put gathered. */
void chan_flush(void);
/* The next message: its header in *h, its payload in buf (PIL_PAYLOAD_MAX
 * bytes). Flushes the output first. Does not return on end of input. */
void chan_get(pil_hdr_t *h, void *buf);
/* Stop the guest: QEMU exits with status 0 (ok) or 1. */
__attribute__((noreturn)) void chan_exit(bool ok);

/* ---- the HAL (hal_pil.c) */

void board_hal_init(hal_t *hal);
/* Hand the frames of a PIL_TX_BATCH step over (a TX message). */
void board_hal_flush_tx(hal_t *hal);
/* A fatal stop: a FAULT message, then the guest exits. */
__attribute__((noreturn)) void board_fatal(pil_fault_t *f);

/* ---- the stack (startup.c) */

/* Bytes of stack ever used (the painted words overwritten), and its size. */
uint32_t board_stack_used(void);
uint32_t board_stack_size(void);
/* True while the guard words below the stack are intact. */
bool board_stack_guard_ok(void);
/* Enable the MPU guard region where the core has one (the M4). */
void board_stack_guard_arm(void);

/* ---- the cycle counter (main.c): SysTick on the instruction-counted clock */
void board_ticks_start(void);
uint32_t board_ticks_stop(void);
/* From the SysTick interrupt: true when the running step has overrun. */
__attribute__((used)) bool board_tick_overrun(void);

/* ---- test-only fault triggers (trigger.c), PIL_TRIGGER_* */
void board_trigger(uint8_t trigger);
/* Set by the LOCKUP trigger: the HardFault handler faults again. */
extern volatile uint32_t board_fault_again;

#endif /* DDRIVE_PIL_BOARD_H */
