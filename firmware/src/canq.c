/* canq.c - lock-free SPSC CAN receive ring; contract and ordering in canq.h. */
#include "canq.h"

#include <string.h>

#if (CANQ_CAPACITY & (CANQ_CAPACITY - 1u)) != 0u || CANQ_CAPACITY == 0u
#error "CANQ_CAPACITY must be a power of two"
#endif

/* Compiler barrier: keeps the (non-volatile) slot copy on its side of the
 * volatile index access. Enough on a single-core Cortex-M (see canq.h). */
#if defined(__GNUC__)
#define CANQ_BARRIER() __asm__ __volatile__("" ::: "memory")
#else
#define CANQ_BARRIER() ((void)0)
#endif

void canq_init(canq_t *q)
{
    memset(q->slot, 0, sizeof q->slot);
    q->head = 0u;
    q->tail = 0u;
    q->drops = 0u;
    q->drops_seen = 0u;
}

bool canq_push(canq_t *q, const hal_can_frame_t *frame)
{
    const uint32_t head = q->head; /* ours: no one else writes it */
    const uint32_t tail = q->tail; /* one load of the consumer's index */

    if ((uint32_t)(head - tail) >= CANQ_CAPACITY) {
        q->drops = q->drops + 1u; /* producer-owned, so this RMW is safe */
        return false;
    }
    q->slot[head & CANQ_MASK] = *frame;
    CANQ_BARRIER(); /* slot written before it is published */
    q->head = head + 1u;
    return true;
}

bool canq_pop(canq_t *q, hal_can_frame_t *frame)
{
    const uint32_t tail = q->tail;
    const uint32_t head = q->head;

    if (head == tail) {
        return false;
    }
    CANQ_BARRIER(); /* head read before the slot it publishes */
    *frame = q->slot[tail & CANQ_MASK];
    CANQ_BARRIER(); /* slot read before it is handed back */
    q->tail = tail + 1u;
    return true;
}

uint32_t canq_count(const canq_t *q)
{
    const uint32_t tail = q->tail;
    const uint32_t head = q->head;
    return (uint32_t)(head - tail);
}

bool canq_take_overrun(canq_t *q)
{
    /* Compare instead of clearing a shared flag: the producer only ever
     * increments drops, the consumer only ever copies it, so no drop that
     * lands between the load and the store is lost (it shows next time). */
    const uint32_t drops = q->drops;
    const bool overrun = drops != q->drops_seen;
    q->drops_seen = drops;
    return overrun;
}

uint32_t canq_drop_count(const canq_t *q)
{
    return q->drops;
}
