/*
 * safety.c - state machine, watchdog, faults and warnings (docs/firmware.md §2, §4, §6).
 */
#include "safety.h"

#include <string.h>

#include "fx.h"

/* Bit numbers of the faults: index into safety_t.deb. */
enum {
    FAULT_BIT_OVERCURRENT_LEFT = 0,
    FAULT_BIT_OVERCURRENT_RIGHT = 1,
    FAULT_BIT_UNDERVOLTAGE = 2,
    FAULT_BIT_ENCODER_LEFT = 3,
    FAULT_BIT_ENCODER_RIGHT = 4,
    FAULT_BIT_COUNT = SAFETY_FAULT_COUNT
};

/* Over-current trip level in mA for a current_limit in mA (0 or less = off). */
static uint32_t overcurrent_trip_ma(int32_t current_limit_ma)
{
    /* The cap first: a limit beyond the one it caps would trip at or above it
     * anyway (the same result as scaling and then capping), and below it the
     * product stays far within 32 bits. */
    const uint32_t cap_limit_ma = (uint32_t)SAFETY_OVERCURRENT_TRIP_MAX_MA *
                                  SAFETY_OVERCURRENT_TRIP_DEN / SAFETY_OVERCURRENT_TRIP_NUM;
    if (current_limit_ma <= 0 || (uint32_t)current_limit_ma > cap_limit_ma) {
        return (uint32_t)SAFETY_OVERCURRENT_TRIP_MAX_MA;
    }
    return (uint32_t)current_limit_ma * SAFETY_OVERCURRENT_TRIP_NUM / SAFETY_OVERCURRENT_TRIP_DEN;
}

/* Advance one debounce with this step's condition; true once it has held for
 * at least debounce_us. Unsigned difference: correct across the time wrap. */
static bool debounce_update(safety_debounce_t *d, bool condition, uint32_t debounce_us,
                            uint32_t now_us)
{
    if (!condition) {
        d->pending = false;
        return false;
    }
    if (!d->pending) {
        d->pending = true;
        d->since_us = now_us;
    }
    return (uint32_t)(now_us - d->since_us) >= debounce_us;
}

void safety_init(safety_t *s, uint32_t now_us)
{
    memset(s, 0, sizeof *s);
    s->wd_last_feed_us = now_us;
    s->wd_action = SAFETY_TIMEOUT_ACTION_STOP;
    /* BOOT has nothing left to wait for: the caller loads the parameters
     * before safety_init, so BOOT -> IDLE at once. */
    s->state = SAFETY_STATE_IDLE;
}

void safety_estop(safety_t *s)
{
    s->state = SAFETY_STATE_ESTOP;
}

bool safety_request_state(safety_t *s, uint8_t request, uint32_t now_us)
{
    if (request == SAFETY_REQUEST_ENABLE && s->state == SAFETY_STATE_IDLE) {
        s->state = SAFETY_STATE_ACTIVE;
        /* A new ACTIVE session: the watchdog counts from its start, not from
         * a motion command of an earlier session. */
        s->wd_last_feed_us = now_us;
        s->wd_expired = false;
        s->wd_off = false;
        return true;
    }
    if (request == SAFETY_REQUEST_CALIBRATE && s->state == SAFETY_STATE_IDLE) {
        s->state = SAFETY_STATE_CALIBRATING;
        s->calibration_failed = false;
        return true;
    }
    if (request == SAFETY_REQUEST_DISABLE &&
        (s->state == SAFETY_STATE_ACTIVE || s->state == SAFETY_STATE_CALIBRATING)) {
        s->state = SAFETY_STATE_IDLE;
        return true;
    }
    return false;
}

bool safety_clear_faults(safety_t *s)
{
    if (s->state != SAFETY_STATE_FAULT && s->state != SAFETY_STATE_ESTOP) {
        return false;
    }
    /* A fault whose cause is still present stays latched; clearing it also
     * restarts its debounce, so it relatches only after a full debounce.
     * Only a test can show the cause of the drive's faults gone
     * (safety_proof_done): ENCODER_* cannot be seen with the motors off, and
     * OVERCURRENT_* reads 0 A with the motors off whatever its cause (one
     * still read then is present: no test). */
    const uint8_t encoder = SAFETY_FAULT_ENCODER_LEFT | SAFETY_FAULT_ENCODER_RIGHT;
    s->proof_wanted = (uint8_t)(s->faults & (encoder | (uint8_t)~s->causes) & SAFETY_FAULT_PROOF);
    s->clear_refused = false;
    uint8_t cleared = (uint8_t)(s->faults & (uint8_t)~(s->causes | SAFETY_FAULT_PROOF));
    s->faults = (uint8_t)(s->faults & (uint8_t)~cleared);
    for (unsigned bit = 0; bit < FAULT_BIT_COUNT; bit++) {
        if ((cleared & (1u << bit)) != 0u) {
            s->deb[bit].pending = false;
        }
    }
    s->state = s->faults == 0u ? SAFETY_STATE_IDLE : SAFETY_STATE_FAULT;
    return true;
}

uint8_t safety_proof_wanted(safety_t *s)
{
    uint8_t w = s->proof_wanted;
    s->proof_wanted = 0u;
    return w;
}

void safety_proof_done(safety_t *s, uint8_t passed, uint8_t failed)
{
    passed = (uint8_t)(passed & SAFETY_FAULT_PROOF);
    s->faults = (uint8_t)(s->faults & (uint8_t)~passed);
    for (unsigned bit = 0; bit < FAULT_BIT_COUNT; bit++) {
        if ((passed & (1u << bit)) != 0u) {
            s->deb[bit].pending = false;
        }
    }
    if ((failed & SAFETY_FAULT_PROOF) != 0u) {
        s->clear_refused = true;
    }
    if (s->state == SAFETY_STATE_FAULT && s->faults == 0u) {
        s->state = SAFETY_STATE_IDLE;
    }
}

void safety_note_e2e(safety_t *s, bool rejected)
{
    s->e2e_error = rejected;
}

void safety_can_status(safety_t *s, bool error, bool bus_off)
{
    s->can_error = error || bus_off;
    if (bus_off && (s->state == SAFETY_STATE_ACTIVE || s->state == SAFETY_STATE_CALIBRATING)) {
        s->state = SAFETY_STATE_IDLE;
    }
}

void safety_feed(safety_t *s, uint32_t now_us)
{
    s->wd_last_feed_us = now_us;
    s->wd_expired = false;
    s->wd_off = false;
}

static void safety_detect_faults(safety_t *s, const safety_cfg_t *cfg,
                                 const safety_inputs_t *in, uint32_t now_us)
{
    uint32_t trip_ma = overcurrent_trip_ma(cfg->current_limit_ma);
    uint8_t causes = 0u;
    uint8_t latch = 0u;

    for (unsigned side = 0; side < 2u; side++) {
        bool oc = fx_abs_u32(in->current_ma[side]) > trip_ma;
        bool still = fx_abs_u32(in->voltage_mv[side]) > cfg->drive_check_mv &&
                     fx_abs_u32(in->speed_mrad_s[side]) < (uint32_t)SAFETY_ENCODER_STILL_MRAD_S;
        unsigned oc_bit = FAULT_BIT_OVERCURRENT_LEFT + side;
        unsigned enc_bit = FAULT_BIT_ENCODER_LEFT + side;

        if (oc) {
            causes = (uint8_t)(causes | (1u << oc_bit));
        }
        if (debounce_update(&s->deb[oc_bit], oc, SAFETY_OVERCURRENT_DEBOUNCE_US, now_us)) {
            latch = (uint8_t)(latch | (1u << oc_bit));
        }
        uint32_t expect = fx_abs_u32(in->expected_ma[side]);
        bool open = expect > cfg->drive_check_ma &&
                    fx_abs_u32(in->current_ma[side]) < expect / SAFETY_OPEN_FRACTION_DEN;
        bool drive_fault = still || open;
        if (drive_fault) {
            causes = (uint8_t)(causes | (1u << enc_bit));
        }
        if (debounce_update(&s->deb[enc_bit], drive_fault, SAFETY_ENCODER_DEBOUNCE_US, now_us)) {
            latch = (uint8_t)(latch | (1u << enc_bit));
        }
    }

    /* Trip below undervoltage_trip, but the cause only counts as gone 0.5 V above. */
    if (in->battery_mv < cfg->undervoltage_clear_mv) {
        causes = (uint8_t)(causes | SAFETY_FAULT_UNDERVOLTAGE);
    }
    if (debounce_update(&s->deb[FAULT_BIT_UNDERVOLTAGE], in->battery_mv < cfg->undervoltage_trip_mv,
                        SAFETY_UNDERVOLTAGE_DEBOUNCE_US, now_us)) {
        latch = (uint8_t)(latch | SAFETY_FAULT_UNDERVOLTAGE);
    }

    s->causes = causes;
    if (latch != 0u) {
        s->faults = (uint8_t)(s->faults | latch);
        if (s->state == SAFETY_STATE_IDLE || s->state == SAFETY_STATE_ACTIVE ||
            s->state == SAFETY_STATE_CALIBRATING) {
            s->state = SAFETY_STATE_FAULT;
        }
    }
}

static void safety_run_watchdog(safety_t *s, const safety_cfg_t *cfg, uint32_t now_us)
{
    if (s->state != SAFETY_STATE_ACTIVE) {
        return;
    }
    /* Track the parameter: a write takes effect at the next step. */
    s->wd_action = cfg->timeout_action;
    if (cfg->cmd_timeout_ms == 0u) {
        /* Off. Switching it on later starts a full period at the first step
         * it is on, instead of comparing against a stale (maybe wrapped)
         * time. */
        s->wd_off = true;
        return;
    }
    if (s->wd_off) {
        s->wd_off = false;
        s->wd_last_feed_us = now_us;
    }
    /* cmd_timeout is at most 60000 ms; clamp so the product fits anyway. */
    uint32_t timeout_ms = cfg->cmd_timeout_ms > 4000000u ? 4000000u : cfg->cmd_timeout_ms;
    if (!s->wd_expired && (uint32_t)(now_us - s->wd_last_feed_us) >= timeout_ms * 1000u) {
        s->wd_expired = true;
    }
}

void safety_step(safety_t *s, const safety_cfg_t *cfg, const safety_inputs_t *in,
                 uint32_t now_us)
{
    safety_detect_faults(s, cfg, in, now_us);
    safety_run_watchdog(s, cfg, now_us);
}

void safety_calibration_done(safety_t *s, bool failed)
{
    if (s->state == SAFETY_STATE_CALIBRATING) {
        s->state = SAFETY_STATE_IDLE;
    }
    s->calibration_failed = failed;
}

safety_state_t safety_state(const safety_t *s)
{
    return s->state;
}

bool safety_motors_enabled(const safety_t *s)
{
    return s->state == SAFETY_STATE_ACTIVE;
}

safety_watchdog_action_t safety_watchdog_action(const safety_t *s)
{
    if (s->state != SAFETY_STATE_ACTIVE || !s->wd_expired) {
        return SAFETY_WATCHDOG_NONE;
    }
    return s->wd_action == SAFETY_TIMEOUT_ACTION_COAST ? SAFETY_WATCHDOG_COAST
                                                       : SAFETY_WATCHDOG_STOP;
}

uint8_t safety_faults(const safety_t *s)
{
    return s->faults;
}

uint8_t safety_causes(const safety_t *s)
{
    return s->causes;
}

uint8_t safety_warnings(const safety_t *s)
{
    uint8_t w = 0u;
    if (s->wd_expired) {
        w = (uint8_t)(w | SAFETY_WARN_CMD_TIMEOUT);
    }
    if (s->nvm_defaults) {
        w = (uint8_t)(w | SAFETY_WARN_NVM_DEFAULTS);
    }
    if (s->rx_overrun) {
        w = (uint8_t)(w | SAFETY_WARN_RX_OVERRUN);
    }
    if (s->e2e_error) {
        w = (uint8_t)(w | SAFETY_WARN_E2E_ERROR);
    }
    if (s->can_error) {
        w = (uint8_t)(w | SAFETY_WARN_CAN_ERROR);
    }
    if (s->clear_refused) {
        w = (uint8_t)(w | SAFETY_WARN_CLEAR_REFUSED);
    }
    if (s->calibration_failed) {
        w = (uint8_t)(w | SAFETY_WARN_CALIBRATION_FAILED);
    }
    return w;
}

void safety_set_nvm_defaults(safety_t *s, bool on)
{
    s->nvm_defaults = on;
}

void safety_note_rx_overrun(safety_t *s)
{
    s->rx_overrun = true;
}

void safety_heartbeat_sent(safety_t *s)
{
    s->rx_overrun = false;
}
