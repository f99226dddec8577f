/*
 * startup.c - reset, vector table, stack paint and guard, and the fault
 * handlers of the PIL board (M0 and M4; docs/pil.md).
 *
 * Every fault ends the run with a FAULT message naming the stacked PC, LR and
 * xPSR (and on the M4 the fault status registers CFSR, HFSR, MMFAR, BFAR),
 * then a semihosting exit: never a parked core the simulator would wait on.
 * A fault while handling one is a lockup; QEMU reports that itself and stops
 * (docs/pil.md).
 */
#include <stdint.h>

#include "board.h"

extern uint32_t _sidata, _sdata, _edata, _sbss, _ebss, _estack, _sguard, _eguard;

#define STACK_PAINT 0xA5A5A5A5u    /* an unused stack word */
#define STACK_GUARD 0x5AFE57ACu    /* a guard word */
#define STACK_PAINT_MARGIN 64u     /* bytes above SP left unpainted at reset */

int main(void);
void Reset_Handler(void);
void HardFault_Handler(void);
void MemManage_Handler(void);
void BusFault_Handler(void);
void UsageFault_Handler(void);
void SysTick_Handler(void);
void Default_Handler(void);
__attribute__((used)) void board_exception(const uint32_t *frame, uint32_t kind);

typedef void (*vector_t)(void);

__attribute__((section(".isr_vector"), used))
const vector_t vector_table[16 + 32] = {
    (vector_t)(uintptr_t)&_estack,
    Reset_Handler,
    Default_Handler,    /* NMI */
    HardFault_Handler,
    MemManage_Handler,  /* M4 only */
    BusFault_Handler,   /* M4 only */
    UsageFault_Handler, /* M4 only */
    0, 0, 0, 0,
    Default_Handler,    /* SVC */
    Default_Handler,    /* DebugMon */
    0,
    Default_Handler,    /* PendSV */
    SysTick_Handler,
    [16 ... 47] = Default_Handler,
};

static uint32_t current_sp(void)
{
    uint32_t sp;
    __asm volatile("mov %0, sp" : "=r"(sp));
    return sp;
}

void Reset_Handler(void)
{
    const uint32_t *src = &_sidata;
    for (uint32_t *dst = &_sdata; dst < &_edata;) {
        *dst++ = *src++;
    }
    for (uint32_t *dst = &_sbss; dst < &_ebss;) {
        *dst++ = 0u;
    }
    for (uint32_t *w = &_sguard; w < &_eguard; w++) {
        *w = STACK_GUARD;
    }
    uint32_t *top = (uint32_t *)(uintptr_t)(current_sp() - STACK_PAINT_MARGIN);
    for (uint32_t *w = &_eguard; w < top; w++) {
        *w = STACK_PAINT;
    }
    (void)main();
    chan_exit(false);
}

uint32_t board_stack_size(void)
{
    return (uint32_t)((uintptr_t)&_estack - (uintptr_t)&_eguard);
}

uint32_t board_stack_used(void)
{
    const uint32_t *w = &_eguard;
    while (w < &_estack && *w == STACK_PAINT) {
        w++;
    }
    return (uint32_t)((uintptr_t)&_estack - (uintptr_t)w);
}

bool board_stack_guard_ok(void)
{
    for (const uint32_t *w = &_sguard; w < &_eguard; w++) {
        if (*w != STACK_GUARD) {
            return false;
        }
    }
    return true;
}

#if defined(__ARM_ARCH_7M__) || defined(__ARM_ARCH_7EM__)
#define SCB_SHCSR (*(volatile uint32_t *)(uintptr_t)0xE000ED24u)
#define SCB_CFSR (*(volatile uint32_t *)(uintptr_t)0xE000ED28u)
#define SCB_HFSR (*(volatile uint32_t *)(uintptr_t)0xE000ED2Cu)
#define SCB_MMFAR (*(volatile uint32_t *)(uintptr_t)0xE000ED34u)
#define SCB_BFAR (*(volatile uint32_t *)(uintptr_t)0xE000ED38u)
#define SCB_SHCSR_FAULTS_ENA (7u << 16) /* MemManage, BusFault, UsageFault enabled */
#define SCB_CFSR_MSTKERR (1u << 4)       /* MemManage on exception entry: no frame stacked */
#define SCB_CFSR_STKERR (1u << 12)       /* BusFault on exception entry: no frame stacked */
#define MPU_CTRL (*(volatile uint32_t *)(uintptr_t)0xE000ED94u)
#define MPU_RNR (*(volatile uint32_t *)(uintptr_t)0xE000ED98u)
#define MPU_RBAR (*(volatile uint32_t *)(uintptr_t)0xE000ED9Cu)
#define MPU_RASR (*(volatile uint32_t *)(uintptr_t)0xE000EDA0u)
#define MPU_CTRL_ENABLE_PRIVDEFENA 0x5u  /* on, the default map for everything else */
/* region 0: XN, AP 110 (read-only: a write faults, the guard check can still read),
 * size 2^(4+1) = 32 bytes (PIL_GUARD), enabled */
#define MPU_RASR_GUARD ((1u << 28) | (6u << 24) | (4u << 1) | 1u)
#endif

void board_stack_guard_arm(void)
{
#if defined(__ARM_ARCH_7M__) || defined(__ARM_ARCH_7EM__)
    /* the configurable faults report as themselves, not escalated */
    SCB_SHCSR |= SCB_SHCSR_FAULTS_ENA;
    /* the guard as a read-only MPU region: an overflow faults at the instruction
     * that writes into it (MemManage), not only at the step's end */
    MPU_RNR = 0u;
    MPU_RBAR = (uint32_t)(uintptr_t)&_sguard;
    MPU_RASR = MPU_RASR_GUARD;
    MPU_CTRL = MPU_CTRL_ENABLE_PRIVDEFENA;
    __asm volatile("dsb\n isb" ::: "memory");
#endif
}

void board_exception(const uint32_t *frame, uint32_t kind)
{
    if (board_fault_again != 0u && kind != PIL_FAULT_OVERRUN) {
        __asm volatile("udf #1"); /* PIL_TRIGGER_LOCKUP: a fault in the HardFault handler */
    }
    pil_fault_t f = { .kind = kind, .sp = (uint32_t)(uintptr_t)frame };
    bool stacked = true;
#if defined(__ARM_ARCH_7M__) || defined(__ARM_ARCH_7EM__)
    /* a fault while stacking (the stack ran into the guard) leaves no frame to read */
    stacked = (SCB_CFSR & (SCB_CFSR_MSTKERR | SCB_CFSR_STKERR)) == 0u;
#endif
    if (stacked) {
        f.lr = frame[5];
        f.pc = frame[6];
        f.xpsr = frame[7];
    }
#if defined(__ARM_ARCH_7M__) || defined(__ARM_ARCH_7EM__)
    f.cfsr = SCB_CFSR;
    f.hfsr = SCB_HFSR;
    f.mmfar = SCB_MMFAR;
    f.bfar = SCB_BFAR;
#endif
    board_fatal(&f);
}

/* The handlers' own stack: a fault may come from a stack that has run into
 * the guard, where the handler could not push a word. */
#define FAULT_STACK_BYTES 512 /* the asm below adds it as a literal */
extern uint32_t board_fault_stack[FAULT_STACK_BYTES / 4];
__attribute__((used, aligned(8))) uint32_t board_fault_stack[FAULT_STACK_BYTES / 4];

/* The handlers: the frame is on the stack EXC_RETURN names (bit 2: PSP); then
 * SP moves to fault_stack and board_exception(frame, kind) never returns.
 * Thumb-1 only, so the M0 runs the same code. */
#define FAULT_ENTRY(name, kind)                                  \
    __attribute__((naked)) void name(void)                       \
    {                                                            \
        __asm volatile(".syntax unified\n"                       \
                       "movs r0, #4\n"                           \
                       "mov r1, lr\n"                            \
                       "tst r0, r1\n"                            \
                       "beq 1f\n"                                \
                       "mrs r0, psp\n"                           \
                       "b 2f\n"                                  \
                       "1: mrs r0, msp\n"                        \
                       "2: movs r1, #" #kind "\n"                \
                       "ldr r2, =board_fault_stack + 512\n"      \
                       "mov sp, r2\n"                            \
                       "ldr r2, =board_exception\n"              \
                       "bx r2\n"                                 \
                       ".ltorg\n");                              \
    }

FAULT_ENTRY(HardFault_Handler, 1)  /* PIL_FAULT_HARDFAULT */
FAULT_ENTRY(MemManage_Handler, 2)  /* PIL_FAULT_MEMMANAGE */
FAULT_ENTRY(BusFault_Handler, 3)   /* PIL_FAULT_BUSFAULT */
FAULT_ENTRY(UsageFault_Handler, 4) /* PIL_FAULT_USAGEFAULT */
FAULT_ENTRY(Default_Handler, 1)    /* an exception nobody expects: as a HardFault */
/* SysTick: count the reload; when the step has overrun (board_tick_overrun),
 * report it as a fault at the interrupted PC (PIL_FAULT_OVERRUN). */
__attribute__((naked)) void SysTick_Handler(void)
{
    __asm volatile(".syntax unified\n"
                   "push {r4, lr}\n"
                   "ldr r2, =board_tick_overrun\n"
                   "blx r2\n"
                   "pop {r4}\n"
                   "pop {r1}\n"
                   "mov lr, r1\n"
                   "cmp r0, #0\n"
                   "bne 1f\n"
                   "bx lr\n"
                   "1: movs r0, #4\n"
                   "tst r0, r1\n"
                   "beq 2f\n"
                   "mrs r0, psp\n"
                   "b 3f\n"
                   "2: mrs r0, msp\n"
                   "3: movs r1, #6\n"
                   "ldr r2, =board_fault_stack + 512\n"
                   "mov sp, r2\n"
                   "ldr r2, =board_exception\n"
                   "bx r2\n"
                   ".ltorg\n");
}
