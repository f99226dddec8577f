/*
 * params.c - the parameter table (docs/firmware.md §7; raw units of proto/ddrive.dbc).
 */
#include "params.h"

#include <stddef.h>

#define W_IDLE ((uint8_t)PARAMS_WRITABLE_IDLE)
#define W_ANY ((uint8_t)PARAMS_WRITABLE_ANY)

/* Ranges are the DBC's value_<name> ranges divided by their scale. */
static const param_desc_t params_table[PARAM_COUNT] = {
    /* node_id takes effect after SAVE and a restart (the caller's business). */
    {PARAM_NODE_ID, "node_id", "", "1", 1, 1, 62, W_IDLE, false},
    {PARAM_WHEEL_RADIUS, "wheel_radius", "m", "1e-06", 50000, 5000, 500000, W_IDLE, false},
    {PARAM_WHEEL_SEPARATION, "wheel_separation", "m", "1e-06", 200000, 20000, 2000000, W_IDLE,
     false},
    {PARAM_ENCODER_CPR, "encoder_cpr", "counts/rev", "1", 1920, 16, 1000000, W_IDLE, false},
    {PARAM_MAX_LINEAR_SPEED, "max_linear_speed", "m/s", "0.001", 1500, 0, 10000, W_ANY, false},
    {PARAM_MAX_ANGULAR_SPEED, "max_angular_speed", "rad/s", "0.001", 6000, 0, 30000, W_ANY, false},
    /* accel limits: 0 = no limit */
    {PARAM_MAX_LINEAR_ACCEL, "max_linear_accel", "m/s^2", "0.001", 2000, 0, 100000, W_ANY, false},
    {PARAM_MAX_ANGULAR_ACCEL, "max_angular_accel", "rad/s^2", "0.001", 10000, 0, 500000, W_ANY,
     false},
    {PARAM_SPEED_KP, "speed_kp", "V/(rad/s)", "0.001", PARAMS_SPEED_KP_DEFAULT_RAW, 0, 100000,
     W_ANY, false},
    {PARAM_SPEED_KI, "speed_ki", "V/rad", "0.001", PARAMS_SPEED_KI_DEFAULT_RAW, 0, 1000000, W_ANY,
     false},
    /* current_limit 0 = off; cmd_timeout 0 = watchdog off */
    {PARAM_CURRENT_LIMIT, "current_limit", "A", "0.001", 4000, 0, 30000, W_ANY, false},
    {PARAM_CMD_TIMEOUT, "cmd_timeout", "s", "0.001", 250, 0, 60000, W_ANY, false},
    {PARAM_TIMEOUT_ACTION, "timeout_action", "", "1", SAFETY_TIMEOUT_ACTION_STOP,
     SAFETY_TIMEOUT_ACTION_STOP, SAFETY_TIMEOUT_ACTION_COAST, W_ANY, false},
    {PARAM_ODOM_PERIOD, "odom_period", "ms", "1", 20, 1, 1000, W_ANY, false},
    {PARAM_HEARTBEAT_PERIOD, "heartbeat_period", "ms", "1", 100, 10, 10000, W_ANY, false},
    /* The range is the DBC signal's (24 bits of major.minor.patch). */
    {PARAM_FIRMWARE_VERSION, "firmware_version", "", "1", PARAMS_FIRMWARE_VERSION_RAW, 0,
     0xFFFFFF, 0u, true},
};

uint32_t params_count(void)
{
    return (uint32_t)PARAM_COUNT;
}

const param_desc_t *params_desc(uint32_t index)
{
    return index < (uint32_t)PARAM_COUNT ? &params_table[index] : NULL;
}

void params_defaults(params_t *p)
{
    for (uint32_t i = 0; i < (uint32_t)PARAM_COUNT; i++) {
        p->raw[i] = params_table[i].default_raw;
    }
}

int32_t params_get(const params_t *p, param_index_t idx)
{
    return (uint32_t)idx < (uint32_t)PARAM_COUNT ? p->raw[idx] : 0;
}

param_status_t params_read(const params_t *p, uint32_t index, int32_t *value_raw)
{
    if (index >= (uint32_t)PARAM_COUNT) {
        *value_raw = 0;
        return PARAM_STATUS_UNKNOWN_INDEX;
    }
    *value_raw = p->raw[index];
    return PARAM_STATUS_OK;
}

bool params_value_in_range(uint32_t index, int32_t value_raw)
{
    const param_desc_t *d = params_desc(index);
    return d != NULL && value_raw >= d->min_raw && value_raw <= d->max_raw;
}

param_status_t params_set(params_t *p, uint32_t index, int32_t value_raw, safety_state_t state)
{
    const param_desc_t *d = params_desc(index);

    if (d == NULL) {
        return PARAM_STATUS_UNKNOWN_INDEX;
    }
    if (d->read_only) {
        return PARAM_STATUS_READ_ONLY;
    }
    if ((uint32_t)state >= (uint32_t)SAFETY_STATE_COUNT ||
        (d->writable_states & (1u << (uint32_t)state)) == 0u) {
        return PARAM_STATUS_NOT_IN_THIS_STATE;
    }
    if (value_raw < d->min_raw || value_raw > d->max_raw) {
        return PARAM_STATUS_OUT_OF_RANGE;
    }
    p->raw[index] = value_raw;
    return PARAM_STATUS_OK;
}

void params_safety_cfg(const params_t *p, safety_cfg_t *cfg)
{
    /* Raw units are already mA (0.001 A) and ms (0.001 s); the ranges are
     * non-negative, so the conversion to unsigned is exact. */
    cfg->current_limit_ma = p->raw[PARAM_CURRENT_LIMIT];
    cfg->cmd_timeout_ms = p->raw[PARAM_CMD_TIMEOUT] > 0 ? (uint32_t)p->raw[PARAM_CMD_TIMEOUT] : 0u;
    cfg->timeout_action = p->raw[PARAM_TIMEOUT_ACTION];
}
