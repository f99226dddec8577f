/*
 * div64.S - the run-time ABI's 64-bit divisions (__aeabi_uldivmod,
 * __aeabi_ldivmod, and the M0+'s 32-bit __aeabi_uidiv/__aeabi_uidivmod at the
 * end) as small shift-subtract loops, in place of libgcc's
 * __udivmoddi4 and __divdi3 (two separate, speed-tuned routines of about
 * 0.9 KiB together on the M0+). The firmware divides 64-bit values only at
 * parameter time and in a few per-step fixed-point conversions, where 32 to
 * 64 loop turns are cheap. The results are those of C's / and %: the
 * quotient truncated toward zero, the remainder with the sign of the
 * numerator (a division by zero, undefined in C, gives an all-ones quotient
 * and the numerator as remainder).
 *
 * Thumb-1 only (ARMv6-M), so the same code serves the M0+ and the M4.
 * tests/tools/test_div64.py runs it under qemu-arm against Python's division.
 */
    .syntax unified
    .thumb

/* The start of a global Thumb function in its own section (for --gc-sections)
 * that saves r4-r7 for ddrive_udivmod64. */
    .macro aeabi_begin name
    .section .text.\name, "ax", %progbits
    .global \name
    .type \name, %function
    .thumb_func
\name:
    push {r4, r5, r6, r7, lr}
    .endm

/* r1:r0 / r3:r2 (unsigned) -> quotient r1:r0, remainder r3:r2; uses r4-r7
 * (the callers below save them). */
    .section .text.ddrive_udivmod64, "ax", %progbits
    .type ddrive_udivmod64, %function
    .thumb_func
ddrive_udivmod64:
    movs r4, #0                 /* remainder, low word */
    movs r5, #0                 /* remainder, high word */
    movs r6, #64                /* quotient bits to go */
    cmp r1, #0
    bne 1f
    movs r1, r0                 /* numerator below 2^32: its first 32 bits */
    movs r0, #0                 /* would only shift zeros into the remainder */
    movs r6, #32
/* after k turns the remainder is at most the numerator's top k bits, so below
 * 2^63 before the last shift: it never carries out of r5 */
1:  adds r0, r0, r0             /* remainder:numerator <<= 1 */
    adcs r1, r1, r1
    adcs r4, r4, r4
    adcs r5, r5, r5
    cmp r5, r3
    bhi 2f
    bne 3f
    cmp r4, r2
    blo 3f
2:  subs r4, r4, r2             /* remainder >= divisor: subtract, quotient bit 1 */
    sbcs r5, r5, r3
    adds r0, r0, #1
3:  subs r6, r6, #1
    bne 1b
    movs r2, r4
    movs r3, r5
    bx lr
    .size ddrive_udivmod64, . - ddrive_udivmod64

/* unsigned long long division and remainder: r1:r0 / r3:r2 -> r1:r0, r3:r2 */
    aeabi_begin __aeabi_uldivmod
    bl ddrive_udivmod64
    pop {r4, r5, r6, r7, pc}
    .size __aeabi_uldivmod, . - __aeabi_uldivmod

/* long long division and remainder: the magnitudes' division, then the
 * quotient negated when the signs differ, the remainder when the numerator
 * is negative */
    aeabi_begin __aeabi_ldivmod
    movs r4, r1                 /* bit 31: the numerator is negative */
    movs r5, r1
    eors r5, r3                 /* bit 31: the quotient is negative */
    push {r4, r5}
    cmp r1, #0
    bge 1f
    movs r4, #0                 /* numerator = -numerator */
    rsbs r0, r0, #0
    sbcs r4, r1
    movs r1, r4
1:  cmp r3, #0
    bge 2f
    movs r4, #0                 /* divisor = -divisor */
    rsbs r2, r2, #0
    sbcs r4, r3
    movs r3, r4
2:  bl ddrive_udivmod64
    pop {r4, r5}
    cmp r5, #0
    bge 3f
    movs r6, #0                 /* quotient = -quotient */
    rsbs r0, r0, #0
    sbcs r6, r1
    movs r1, r6
3:  cmp r4, #0
    bge 4f
    movs r6, #0                 /* remainder = -remainder */
    rsbs r2, r2, #0
    sbcs r6, r3
    movs r3, r6
4:  pop {r4, r5, r6, r7, pc}
    .size __aeabi_ldivmod, . - __aeabi_ldivmod

/* unsigned division and remainder, 32 bits (the M0+ has no divide
 * instruction; the M4's udiv leaves these unreferenced, so --gc-sections
 * drops them): r0 / r1 -> quotient r0, remainder r1, in place of libgcc's
 * unrolled __udivsi3 (about 0.25 KiB). After k turns the remainder is at most
 * the numerator's top k bits, so it never carries out of r2. */
    .section .text.__aeabi_uidivmod, "ax", %progbits
    .global __aeabi_uidivmod
    .type __aeabi_uidivmod, %function
    .global __aeabi_uidiv
    .type __aeabi_uidiv, %function
    .thumb_func
__aeabi_uidivmod:
    .thumb_func
__aeabi_uidiv:
    movs r2, #0                 /* remainder */
    movs r3, #32                /* quotient bits to go */
1:  adds r0, r0, r0             /* remainder:numerator <<= 1 */
    adcs r2, r2, r2
    cmp r2, r1
    blo 2f
    subs r2, r2, r1             /* remainder >= divisor: subtract, quotient bit 1 */
    adds r0, r0, #1
2:  subs r3, r3, #1
    bne 1b
    movs r1, r2
    bx lr
    .size __aeabi_uidivmod, . - __aeabi_uidivmod
    .size __aeabi_uidiv, . - __aeabi_uidiv
