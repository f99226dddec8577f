/*
 * startup.c - reset and vector table for the Cortex-M board (M0+ and M4).
 *
 * The vector table holds the initial stack pointer, the 15 system
 * exceptions and 32 interrupt lines (all an M0+ has; enough for this board on
 * an M4). Every handler main.c does not define falls to Default_Handler,
 * which parks the core.
 */
#include <stdint.h>

/* Symbols of link.ld. */
extern uint32_t _sidata; /* load address of .data in flash */
extern uint32_t _sdata;  /* start of .data in RAM */
extern uint32_t _edata;  /* end of .data in RAM */
extern uint32_t _sbss;   /* start of .bss */
extern uint32_t _ebss;   /* end of .bss */
extern uint32_t _estack; /* top of RAM: the initial stack pointer */

int main(void);

void Reset_Handler(void);
void Default_Handler(void);

#define DEFAULT_HANDLER __attribute__((weak, alias("Default_Handler")))
void NMI_Handler(void) DEFAULT_HANDLER;
void HardFault_Handler(void) DEFAULT_HANDLER;
void MemManage_Handler(void) DEFAULT_HANDLER;  /* M4 only; reserved on M0+ */
void BusFault_Handler(void) DEFAULT_HANDLER;   /* M4 only */
void UsageFault_Handler(void) DEFAULT_HANDLER; /* M4 only */
void SVC_Handler(void) DEFAULT_HANDLER;
void DebugMon_Handler(void) DEFAULT_HANDLER;   /* M4 only */
void PendSV_Handler(void) DEFAULT_HANDLER;
void SysTick_Handler(void) DEFAULT_HANDLER;
void CAN_RX0_IRQHandler(void) DEFAULT_HANDLER; /* IRQ 20 (board.h BOARD_CAN_RX_IRQN) */
void CAN_RX1_IRQHandler(void) DEFAULT_HANDLER; /* IRQ 21 (board.h BOARD_CAN_RX1_IRQN) */

typedef void (*vector_t)(void);

typedef struct {
    uint32_t *initial_sp;  /* loaded into MSP at reset */
    vector_t system[15];   /* exceptions 1..15 */
    vector_t irq[32];      /* interrupt lines 0..31 */
} vector_table_t;

__attribute__((section(".isr_vector"), used))
const vector_table_t vector_table = {
    .initial_sp = &_estack,
    .system = {
        Reset_Handler,      /* 1 */
        NMI_Handler,        /* 2 */
        HardFault_Handler,  /* 3 */
        MemManage_Handler,  /* 4 */
        BusFault_Handler,   /* 5 */
        UsageFault_Handler, /* 6 */
        0, 0, 0, 0,         /* 7..10 reserved */
        SVC_Handler,        /* 11 */
        DebugMon_Handler,   /* 12 */
        0,                  /* 13 reserved */
        PendSV_Handler,     /* 14 */
        SysTick_Handler,    /* 15 */
    },
    .irq = {
        Default_Handler, Default_Handler, Default_Handler, Default_Handler,       /* 0..3 */
        Default_Handler, Default_Handler, Default_Handler, Default_Handler,       /* 4..7 */
        Default_Handler, Default_Handler, Default_Handler, Default_Handler,       /* 8..11 */
        Default_Handler, Default_Handler, Default_Handler, Default_Handler,       /* 12..15 */
        Default_Handler, Default_Handler, Default_Handler, Default_Handler,       /* 16..19 */
        CAN_RX0_IRQHandler, CAN_RX1_IRQHandler, Default_Handler, Default_Handler, /* 20..23 */
        Default_Handler, Default_Handler, Default_Handler, Default_Handler,       /* 24..27 */
        Default_Handler, Default_Handler, Default_Handler, Default_Handler,       /* 28..31 */
    },
};

void Reset_Handler(void)
{
    /* Initialised data from flash, then zeroed data: what C expects of
     * static storage before main. Word copies: link.ld aligns all four ends. */
    const uint32_t *src = &_sidata;
    for (uint32_t *dst = &_sdata; dst < &_edata;) {
        *dst++ = *src++;
    }
    for (uint32_t *dst = &_sbss; dst < &_ebss;) {
        *dst++ = 0u;
    }
    (void)main();
    for (;;) {
        /* main never returns; if it did, park here */
    }
}

void Default_Handler(void)
{
    for (;;) {
        /* an unexpected exception: park (the watchdog of a real board would reset) */
    }
}
