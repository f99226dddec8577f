/*
 * trigger.c - the PIL board's test-only fault triggers (pil_proto.h
 * PIL_TRIGGER_*): the simulator's --pil-trigger asks for one at a step, and the
 * board makes that fault happen just before the firmware's step, so the tests
 * of docs/pil.md's fault reports need nothing in firmware/src.
 */
#include <stdint.h>

#include "board.h"

extern uint32_t _sguard;

volatile uint32_t board_fault_again;

/* The dive recurses while SP is this far above the guard's base: its last
 * frames reach into the guard, and at most a frame below it (into the unused
 * RAM between .bss and the stack, link.ld). */
#define DIVE_FLOOR 0u

static uint32_t current_sp(void)
{
    uint32_t sp;
    __asm volatile("mov %0, sp" : "=r"(sp));
    return sp;
}

/* Recursion that eats the stack down into the guard. */
__attribute__((noinline)) static uint32_t dive(uint32_t depth)
{
    volatile uint32_t pad[4];
    pad[0] = depth;
    if (current_sp() > (uint32_t)(uintptr_t)&_sguard + DIVE_FLOOR + sizeof pad) {
        return dive(depth + 1u) + pad[0];
    }
    pad[1] = depth; /* the frame's words in the guard */
    pad[2] = depth;
    pad[3] = depth;
    return pad[0];
}

void board_trigger(uint8_t trigger)
{
    switch (trigger) {
    case PIL_TRIGGER_HARDFAULT:
        __asm volatile("udf #0");
        break;
    case PIL_TRIGGER_LOCKUP:
        board_fault_again = 1u;
        __asm volatile("udf #0");
        break;
    case PIL_TRIGGER_STACK:
        (void)dive(0u);
        break;
    case PIL_TRIGGER_HANG:
        for (;;) {
            __asm volatile("" ::: "memory");
        }
    default:
        break;
    }
}
