/*
 * main.c - the Cortex-M board's main(): owns the one firmware instance and
 * the one HAL instance (the board's only singletons, as sim/main.c is the
 * simulator's), counts microseconds with SysTick, steps the firmware at
 * FW_STEP_PERIOD_US and feeds it received CAN frames from the CAN interrupt.
 */
#include <stdint.h>

#include "board.h"
#include "fw.h"

#define SYST_CSR (*(volatile uint32_t *)(uintptr_t)0xE000E010u)  /* SysTick control */
#define SYST_RVR (*(volatile uint32_t *)(uintptr_t)0xE000E014u)  /* reload value */
#define SYST_CVR (*(volatile uint32_t *)(uintptr_t)0xE000E018u)  /* current value */
#define SYST_CSR_ENABLE_TICKINT_CORECLK 0x7u
#define NVIC_ISER0 (*(volatile uint32_t *)(uintptr_t)0xE000E100u) /* interrupt set-enable */

#define TICK_US (1000000u / BOARD_SYSTICK_HZ) /* microseconds per SysTick interrupt */
/* A step later than this many periods (a debugger halt, a long NVM save)
 * skips the missed steps instead of running them back to back. */
#define MAX_LATE_STEPS 4u

static fw_t fw;
static hal_t hal;
/* Microseconds since reset, free-running (wraps after 71.6 min). Written only
 * by SysTick_Handler; an aligned 32-bit load in main is a single access. */
static volatile uint32_t systick_us;

void SysTick_Handler(void);
void CAN_RX0_IRQHandler(void);
void CAN_RX1_IRQHandler(void);

void SysTick_Handler(void)
{
    systick_us += TICK_US;
}

void CAN_RX0_IRQHandler(void)
{
    hal_can_frame_t frame;
    /* Empty the 3-deep hardware FIFO into the firmware's queue. */
    while (board_can_rx_pop(&hal, &frame)) {
        fw_can_rx_isr(&fw, &frame);
    }
}

void CAN_RX1_IRQHandler(void)
{
    /* The ESTOP FIFO (hal_can_estop_filter): latched, never queued. Same
     * priority as FIFO 0's interrupt, so neither preempts the other. */
    while (board_can_rx1_pop(&hal)) {
        fw_can_estop_isr(&fw);
    }
}

static void irq_disable(void)
{
    __asm volatile("cpsid i" ::: "memory");
}

static void irq_enable(void)
{
    __asm volatile("cpsie i" ::: "memory");
}

static void wait_for_interrupt(void)
{
    __asm volatile("wfi" ::: "memory");
}

int main(void)
{
    board_hal_init(&hal);

    SYST_RVR = BOARD_CPU_HZ / BOARD_SYSTICK_HZ - 1u;
    SYST_CVR = 0u;
    SYST_CSR = SYST_CSR_ENABLE_TICKINT_CORECLK;

    uint32_t step_us = systick_us;
    fw_init(&fw, &hal, step_us, 0);
    /* Frames may arrive only once fw is initialised. */
    NVIC_ISER0 = 1u << BOARD_CAN_RX_IRQN | 1u << BOARD_CAN_RX1_IRQN;

    for (;;) {
        /* With interrupts masked a pending interrupt still ends the WFI, so a
         * SysTick between the check and the WFI cannot be slept through. */
        irq_disable();
        uint32_t now = systick_us;
        uint32_t late = (uint32_t)(now - step_us);
        if (late < FW_STEP_PERIOD_US) {
            wait_for_interrupt();
            irq_enable();
            continue;
        }
        irq_enable();
        if (late >= MAX_LATE_STEPS * FW_STEP_PERIOD_US) {
            step_us = now;
        } else {
            step_us += FW_STEP_PERIOD_US;
        }
        fw_step(&fw, step_us);
        /* a pending SAVE, between this step and the next (fw.h): the motors are off */
        fw_background(&fw);
    }
}
