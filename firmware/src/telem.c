/* telem.c - periodic telemetry scheduler; contract in telem.h. */
#include "telem.h"

#include <stdbool.h>

static uint32_t period_ms_clamp(uint32_t period_ms)
{
    if (period_ms < TELEM_PERIOD_MIN_MS) {
        return TELEM_PERIOD_MIN_MS;
    }
    if (period_ms > TELEM_PERIOD_MAX_MS) {
        return TELEM_PERIOD_MAX_MS;
    }
    return period_ms;
}

static uint32_t period_ms_to_us(uint32_t period_ms)
{
    return period_ms_clamp(period_ms) * 1000u; /* <= 1e9, no overflow */
}

/* True (and the deadline advanced) when s is due at now_us. */
static bool sched_due(telem_sched_t *s, uint32_t now_us)
{
    /* Wrap-safe lateness: difference in unsigned, then read as signed. */
    const int32_t late_us = (int32_t)(uint32_t)(now_us - s->next_us);

    if (late_us < 0) {
        return false;
    }
    if ((uint32_t)late_us >= s->period_us) {
        s->next_us = now_us + s->period_us; /* a period or more late: resync */
    } else {
        s->next_us = s->next_us + s->period_us; /* absolute grid: no drift */
    }
    return true;
}

static void sched_set_period(telem_sched_t *s, uint32_t period_ms)
{
    const uint32_t period_us = period_ms_to_us(period_ms);
    /* previous deadline + new period; all modulo 2^32 */
    s->next_us = s->next_us - s->period_us + period_us;
    s->period_us = period_us;
}

void telem_init(telem_t *t, uint32_t now_us, uint32_t odom_period_ms,
                uint32_t heartbeat_period_ms)
{
    t->heartbeat.period_us = period_ms_to_us(heartbeat_period_ms);
    t->heartbeat.next_us = now_us;
    t->odom.period_us = period_ms_to_us(odom_period_ms);
    /* Half an odom period (whole ms) after the heartbeat: see telem.h. */
    t->odom.next_us = now_us + (period_ms_clamp(odom_period_ms) >> 1) * 1000u;
}

uint32_t telem_due(telem_t *t, uint32_t now_us)
{
    uint32_t mask = 0u;
    if (sched_due(&t->heartbeat, now_us)) {
        mask |= TELEM_GROUP_HEARTBEAT;
    }
    if (sched_due(&t->odom, now_us)) {
        mask |= TELEM_GROUP_ODOM;
    }
    return mask;
}

void telem_set_odom_period(telem_t *t, uint32_t odom_period_ms)
{
    sched_set_period(&t->odom, odom_period_ms);
}

void telem_set_heartbeat_period(telem_t *t, uint32_t heartbeat_period_ms)
{
    sched_set_period(&t->heartbeat, heartbeat_period_ms);
}
