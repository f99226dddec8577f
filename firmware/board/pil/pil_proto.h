/*
 * pil_proto.h - the processor-in-the-loop channel between ddrive-sim (sim/pil.c)
 * and the PIL board's image running in QEMU (docs/pil.md).
 *
 * Two pipes carry a stream of messages each way: a pil_hdr_t, then len bytes of
 * payload. Both ends are little-endian and lay these structs out alike (only
 * naturally aligned fixed-width fields; sim/pil.c checks the sizes). The guest
 * reads the pipe ddrive-sim gives QEMU as fd PIL_FD_IN and writes the one at
 * PIL_FD_OUT, opened through semihosting (SYS_OPEN "/proc/self/fd/N").
 *
 * One control step: the simulator sends any EVENTS (received frames and ESTOPs,
 * in arrival order), then STEP with the sensor readings; the guest runs fw_step,
 * asking NVM_READ, NVM_WRITE and (with PIL_TX_ASK) SEND as the firmware calls
 * them, each answered by a REPLY, and ends with DONE. INIT is STEP for fw_init.
 */
#ifndef DDRIVE_PIL_PROTO_H
#define DDRIVE_PIL_PROTO_H

#include <stdint.h>

#include "fw.h"
#include "hal.h"

#define PIL_FD_IN 3               /* guest reads: simulator -> guest */
#define PIL_FD_OUT 4              /* guest writes: guest -> simulator */
#define PIL_MAGIC 0x314C4950u     /* "PIL1" in HELLO: the channel's version */
#define PIL_PAYLOAD_MAX 1024u     /* longest payload either way */
#define PIL_EVENTS_MAX 48u        /* events per EVENTS message */
#define PIL_TX_BATCH_MAX 32u      /* frames per TX message */
#define PIL_NVM_CHUNK 512u        /* bytes per NVM_READ / NVM_WRITE */
/* The calibration loop of HELLO: this many instructions (main.c's spin(),
 * PIL_CAL_LOOP_TURNS turns of two, plus its call), so the simulator can turn
 * SysTick ticks on QEMU's -icount clock into instructions. */
#define PIL_CAL_LOOP_TURNS 10000u
#define PIL_CAL_LOOP_INSNS (2u * PIL_CAL_LOOP_TURNS + 3u)

/* Message types, simulator -> guest. */
#define PIL_MSG_INIT 1u           /* pil_step_t: run fw_init */
#define PIL_MSG_STEP 2u           /* pil_step_t: run fw_step */
#define PIL_MSG_EVENTS 3u         /* u32 count, then count pil_event_t */
#define PIL_MSG_REPLY 4u          /* pil_reply_t (+ data for NVM_READ) */
#define PIL_MSG_QUIT 5u           /* no payload: answer BYE and exit */
#define PIL_MSG_PING 6u           /* no payload: answer PONG (the channel's own cost, --pil-stats) */
/* Message types, guest -> simulator. */
#define PIL_MSG_HELLO 16u         /* pil_hello_t, once at boot */
#define PIL_MSG_DONE 17u          /* pil_done_t: the step (or init) returned */
#define PIL_MSG_TX 18u            /* u32 count, then count hal_can_frame_t: sent, PIL_TX_BATCH */
#define PIL_MSG_SEND 19u          /* hal_can_frame_t: one send, PIL_TX_ASK; REPLY says ok */
#define PIL_MSG_NVM_READ 20u      /* pil_nvm_t; REPLY ok, then len bytes */
#define PIL_MSG_NVM_WRITE 21u     /* pil_nvm_t, then len bytes; REPLY ok */
#define PIL_MSG_ESTOP_FILTER 22u  /* u16 estop_a, u16 estop_b: hal_can_estop_filter */
#define PIL_MSG_FAULT 23u         /* pil_fault_t: the guest stopped (then it exits) */
#define PIL_MSG_BYE 24u           /* pil_bye_t: answer to QUIT */
#define PIL_MSG_PONG 25u          /* no payload: answer to PING */

/* How hal_can_send answers during a step (pil_step_t.tx_mode). */
#define PIL_TX_BATCH 0u           /* every send succeeds (no bus, TEC 0, no can-tx-fail):
                                     frames go out in TX messages, no round trip */
#define PIL_TX_ASK 1u             /* each send asks the simulator (SEND, REPLY) */

/* Test-only fault triggers (pil_step_t.trigger), obeyed by the PIL board alone
 * (firmware/board/pil/trigger.c), never by firmware/src. */
#define PIL_TRIGGER_NONE 0u
#define PIL_TRIGGER_HARDFAULT 1u  /* a load from an unmapped address */
#define PIL_TRIGGER_LOCKUP 2u     /* a fault inside the HardFault handler */
#define PIL_TRIGGER_STACK 3u      /* unbounded recursion into the stack guard */
#define PIL_TRIGGER_HANG 4u       /* a step that never returns */

/* What a fault report says (pil_fault_t.kind). */
#define PIL_FAULT_HARDFAULT 1u    /* HardFault (or, on the M4, an escalated fault) */
#define PIL_FAULT_MEMMANAGE 2u    /* M4: MemManage (the MPU stack guard) */
#define PIL_FAULT_BUSFAULT 3u     /* M4 */
#define PIL_FAULT_USAGEFAULT 4u   /* M4 */
#define PIL_FAULT_STACK 5u        /* the stack's guard words were overwritten */
#define PIL_FAULT_OVERRUN 6u      /* a step ran past its instruction budget */
#define PIL_FAULT_PROTOCOL 7u     /* the guest got a message it cannot take */
#define PIL_FAULT_LOCKUP 8u       /* a fault while handling a fault */

typedef struct {
    uint16_t type;                /* PIL_MSG_* */
    uint16_t len;                 /* payload bytes that follow, <= PIL_PAYLOAD_MAX */
} pil_hdr_t;

/* INIT and STEP: what the sensors read during this step (the plant does not
 * move within a step, so each reads the same all step). */
typedef struct {
    uint32_t now_us;              /* fw_init / fw_step time base */
    int32_t current_ma[HAL_SIDE_COUNT]; /* hal_current_read_ma */
    uint32_t battery_mv;          /* hal_battery_read_mv */
    uint32_t nvm_size;            /* hal_nvm_size */
    uint16_t encoder[HAL_SIDE_COUNT]; /* hal_encoder_read */
    uint8_t can_state;            /* hal_can_error_state at the start of the step */
    uint8_t tx_mode;              /* PIL_TX_* */
    uint8_t node_override;        /* INIT: fw_init's node_override */
    uint8_t trigger;              /* PIL_TRIGGER_*: test only */
    uint8_t pad[2];
} pil_step_t;

#define PIL_EVENT_RX 0u           /* fw_can_rx_isr(frame) */
#define PIL_EVENT_ESTOP 1u        /* fw_can_estop_isr() */

typedef struct {
    hal_can_frame_t frame;        /* PIL_EVENT_RX: the frame */
    uint8_t kind;                 /* PIL_EVENT_* */
    uint8_t pad[3];
} pil_event_t;

typedef struct {
    uint32_t ok;                  /* the HAL call's result: 1 true, 0 false */
    uint32_t can_state;           /* hal_can_error_state after it */
} pil_reply_t;

typedef struct {
    uint32_t addr;
    uint32_t len;                 /* <= PIL_NVM_CHUNK */
} pil_nvm_t;

typedef struct {
    uint32_t ticks;               /* SysTick ticks the step took (docs/pil.md: instructions) */
    int16_t duty_q15[HAL_SIDE_COUNT]; /* last hal_pwm_set of each side */
    fw_status_t status;           /* fw_get_status after the step */
} pil_done_t;

typedef struct {
    uint32_t magic;               /* PIL_MAGIC */
    uint32_t cpuid;               /* SCB->CPUID: which core */
    uint32_t stack_size;          /* bytes between the guard and the top of RAM */
    uint32_t cal_base_ticks;      /* SysTick ticks of an empty measurement */
    uint32_t cal_loop_ticks;      /* ... of one around PIL_CAL_LOOP_INSNS instructions */
} pil_hello_t;

typedef struct {
    uint32_t kind;                /* PIL_FAULT_* */
    uint32_t pc;                  /* stacked PC (where it happened) */
    uint32_t lr;                  /* stacked LR */
    uint32_t xpsr;                /* stacked xPSR */
    uint32_t sp;                  /* SP at the fault (the exception frame) */
    uint32_t cfsr;                /* M4: SCB->CFSR; M0: 0 (it has none) */
    uint32_t hfsr;                /* M4: SCB->HFSR; M0: 0 */
    uint32_t mmfar;               /* M4: SCB->MMFAR; M0: 0 */
    uint32_t bfar;                /* M4: SCB->BFAR; M0: 0 */
    uint32_t stack_used;          /* stack high-water mark, bytes */
} pil_fault_t;

typedef struct {
    uint32_t stack_used;          /* stack high-water mark over the run, bytes */
    uint32_t stack_size;          /* bytes available */
} pil_bye_t;

#endif /* DDRIVE_PIL_PROTO_H */
