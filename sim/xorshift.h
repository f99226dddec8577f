/*
 * xorshift.h - the simulator's repeatable percentage draws (can-rx-drop in
 * faults.c, can-tx-fail in hal_sim.c): one xorshift64 step per draw.
 */
#ifndef DDRIVE_SIM_XORSHIFT_H
#define DDRIVE_SIM_XORSHIFT_H

#include <stdbool.h>
#include <stdint.h>

/* Advances *state (xorshift64, never 0) and returns true with probability
 * percent / 100, in steps of 1e-4 %. */
static inline bool xorshift_percent_draw(uint64_t *state, double percent)
{
    *state ^= *state << 13;
    *state ^= *state >> 7;
    *state ^= *state << 17;
    return (double)(*state % 1000000u) < percent * 10000.0;
}

#endif /* DDRIVE_SIM_XORSHIFT_H */
