/*
 * main.c - the PIL board's main() (docs/pil.md): owns the one firmware and
 * HAL instance, says HELLO, then obeys the simulator's messages: EVENTS
 * (the CAN receive interrupts), INIT (fw_init), STEP (fw_step), QUIT. The
 * simulator is the clock: the guest never waits on a timer of its own, so
 * under QEMU's -icount every run executes the same instructions.
 *
 * SysTick counts the step: QEMU clocks it from the instruction counter, so
 * its ticks are instructions times a constant the HELLO's calibration loop
 * measures. It also bounds a step: one that runs to its reload (2^24 ticks)
 * has hung, and the SysTick handler reports where (startup.c).
 */
#include <stdint.h>

#include "board.h"
#include "fw.h"

#define SYST_CSR (*(volatile uint32_t *)(uintptr_t)0xE000E010u)
#define SYST_RVR (*(volatile uint32_t *)(uintptr_t)0xE000E014u)
#define SYST_CVR (*(volatile uint32_t *)(uintptr_t)0xE000E018u)
#define SYST_CSR_ENABLE_TICKINT_CPUCLK 0x7u
#define SYST_RELOAD 0x00FFFFFFu
#define SCB_CPUID (*(volatile uint32_t *)(uintptr_t)0xE000ED00u)

static fw_t fw;
static hal_t hal;
static uint8_t msg[PIL_PAYLOAD_MAX] __attribute__((aligned(4)));

/* SysTick runs free (reprogramming it each step would cost QEMU a timer
 * update, and a wake-up of its main loop, per step); a step is the
 * difference of two readings plus the reloads between them. */
static volatile uint32_t systick_wraps; /* reloads so far (SysTick_Handler) */
static uint32_t step_wraps;             /* systick_wraps at the step's start */
static uint32_t step_cvr;               /* SYST_CVR at the step's start */
static volatile bool step_active;       /* a step is being measured */

static void ticks_init(void)
{
    SYST_RVR = SYST_RELOAD;
    SYST_CVR = 0u;
    SYST_CSR = SYST_CSR_ENABLE_TICKINT_CPUCLK;
}

void board_ticks_start(void)
{
    step_wraps = systick_wraps;
    step_cvr = SYST_CVR;
    step_active = true;
}

uint32_t board_ticks_stop(void)
{
    uint32_t cvr = SYST_CVR;
    uint32_t wraps = systick_wraps - step_wraps;
    step_active = false;
    /* counting down, modulo the 2^24 period; steps are far shorter, but a
     * long one adds the periods past its first reload */
    return ((step_cvr - cvr) & SYST_RELOAD) + (wraps > 1u ? (wraps - 1u) << 24 : 0u);
}

/* The SysTick reload: a step that sees two has run at least 2^24 ticks
 * (about 8 million instructions, docs/pil.md): it is reported as hung. */
__attribute__((used)) bool board_tick_overrun(void)
{
    systick_wraps++;
    return step_active && systick_wraps - step_wraps >= 2u;
}

/* PIL_CAL_LOOP_INSNS instructions with its call: two per turn, then bx. */
__attribute__((naked, noinline)) static void spin(uint32_t turns)
{
    (void)turns;
    __asm volatile(".syntax unified\n"
                   "1: subs r0, r0, #1\n"
                   "   bne 1b\n"
                   "   bx lr\n");
}

static void hello(void)
{
    pil_hello_t h = { .magic = PIL_MAGIC, .cpuid = SCB_CPUID, .stack_size = board_stack_size() };
    board_ticks_start();
    h.cal_base_ticks = board_ticks_stop();
    board_ticks_start();
    spin(PIL_CAL_LOOP_TURNS);
    h.cal_loop_ticks = board_ticks_stop();
    chan_put(PIL_MSG_HELLO, &h, sizeof h, NULL, 0);
}

static __attribute__((noreturn)) void protocol_error(const pil_hdr_t *h)
{
    pil_fault_t f = { .kind = PIL_FAULT_PROTOCOL, .pc = h->type, .lr = h->len };
    board_fatal(&f);
}

static void events(const pil_hdr_t *h)
{
    uint32_t n;
    __builtin_memcpy(&n, msg, sizeof n);
    if (n > PIL_EVENTS_MAX || h->len != sizeof n + n * sizeof(pil_event_t)) {
        protocol_error(h);
    }
    for (uint32_t i = 0; i < n; i++) {
        pil_event_t e;
        __builtin_memcpy(&e, msg + sizeof n + i * sizeof e, sizeof e);
        if (e.kind == PIL_EVENT_ESTOP) {
            fw_can_estop_isr(&fw);
        } else {
            fw_can_rx_isr(&fw, &e.frame);
        }
    }
}

static void step(const pil_hdr_t *h)
{
    pil_done_t d;
    if (h->len != sizeof hal.in) {
        protocol_error(h);
    }
    __builtin_memcpy(&hal.in, msg, sizeof hal.in);
    hal.can_state = hal.in.can_state;
    board_ticks_start();
    board_trigger(hal.in.trigger);
    if (h->type == PIL_MSG_INIT) {
        fw_init(&fw, &hal, hal.in.now_us, hal.in.node_override);
    } else {
        fw_step(&fw, hal.in.now_us);
    }
    d.ticks = board_ticks_stop();
    if (h->type != PIL_MSG_INIT)
        fw_background(&fw); /* between steps, as the product's main loop: a pending SAVE */
    if (!board_stack_guard_ok()) {
        pil_fault_t f = { .kind = PIL_FAULT_STACK };
        board_fatal(&f);
    }
    board_hal_flush_tx(&hal);
    d.duty_q15[HAL_SIDE_LEFT] = hal.duty_q15[HAL_SIDE_LEFT];
    d.duty_q15[HAL_SIDE_RIGHT] = hal.duty_q15[HAL_SIDE_RIGHT];
    fw_get_status(&fw, &d.status);
    chan_put(PIL_MSG_DONE, &d, sizeof d, NULL, 0);
}

int main(void)
{
    board_hal_init(&hal);
    ticks_init();
    board_stack_guard_arm();
    if (!chan_open()) {
        chan_exit(false); /* no semihosting, or QEMU was not started by ddrive-sim */
    }
    hello();
    for (;;) {
        pil_hdr_t h;
        chan_get(&h, msg);
        switch (h.type) {
        case PIL_MSG_EVENTS:
            events(&h);
            break;
        case PIL_MSG_INIT:
        case PIL_MSG_STEP:
            step(&h);
            break;
        case PIL_MSG_PING:
            chan_put(PIL_MSG_PONG, NULL, 0, NULL, 0);
            break;
        case PIL_MSG_QUIT: {
            pil_bye_t b = { .stack_used = board_stack_used(), .stack_size = board_stack_size() };
            chan_put(PIL_MSG_BYE, &b, sizeof b, NULL, 0);
            chan_flush();
            chan_exit(true);
        }
        default:
            protocol_error(&h);
        }
    }
}
