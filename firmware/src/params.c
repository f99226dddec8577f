/*
 * params.c - the rules for changing parameters; their table (defaults, ranges,
 * access) is generated from proto/ddrive.dbc (ddrive_params.c, params.h).
 */
#include "params.h"

#include <stddef.h>

/* The safety module takes current_limit in mA and cmd_timeout in ms. */
PARAMS_UNIT_CHECK(CURRENT_LIMIT, 1000);
PARAMS_UNIT_CHECK(CMD_TIMEOUT, 1000);
/* The absolute over-current trip never cuts the trip of a current_limit the DBC allows. */
typedef char params_check_overcurrent_cap[((int64_t)PARAM_CURRENT_LIMIT_MAX_RAW * SAFETY_OVERCURRENT_TRIP_NUM /
                                               SAFETY_OVERCURRENT_TRIP_DEN <= SAFETY_OVERCURRENT_TRIP_MAX_MA)
                                              ? 1 : -1];
/* ... undervoltage_trip in mV, motor_resistance in units of 0.1 mOhm. */
PARAMS_UNIT_CHECK(UNDERVOLTAGE_TRIP, 1000);
PARAMS_UNIT_IS(MOTOR_RESISTANCE, 10000);
/* timeout_action is passed through: the DBC's value table is safety's. */
typedef char params_check_timeout_action[(PARAM_TIMEOUT_ACTION_STOP == SAFETY_TIMEOUT_ACTION_STOP &&
                                          PARAM_TIMEOUT_ACTION_COAST == SAFETY_TIMEOUT_ACTION_COAST)
                                             ? 1 : -1];

uint32_t params_count(void)
{
    return (uint32_t)PARAM_COUNT;
}

const param_desc_t *params_desc(uint32_t index)
{
    return index < (uint32_t)PARAM_COUNT ? &ddrive_params_table[index] : NULL;
}

void params_defaults(params_t *p)
{
    for (uint32_t i = 0; i < (uint32_t)PARAM_COUNT; i++) {
        p->raw[i] = ddrive_params_table[i].default_raw;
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

param_access_t params_access(uint32_t index)
{
    return index < (uint32_t)PARAM_COUNT ? (param_access_t)ddrive_params_access[index] : PARAM_ACCESS_READ_ONLY;
}

bool params_read_only(uint32_t index)
{
    return index < (uint32_t)PARAM_COUNT && params_access(index) == PARAM_ACCESS_READ_ONLY;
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
    switch (params_access(index)) {
    case PARAM_ACCESS_ANY:
        if ((uint32_t)state >= (uint32_t)SAFETY_STATE_COUNT) {
            return PARAM_STATUS_NOT_IN_THIS_STATE;
        }
        break;
    case PARAM_ACCESS_IDLE:
        if (state != SAFETY_STATE_IDLE) {
            return PARAM_STATUS_NOT_IN_THIS_STATE;
        }
        break;
    case PARAM_ACCESS_STOPPED: /* the motors not driven: a way out of a FAULT it caused */
        if (state != SAFETY_STATE_IDLE && state != SAFETY_STATE_FAULT && state != SAFETY_STATE_ESTOP) {
            return PARAM_STATUS_NOT_IN_THIS_STATE;
        }
        break;
    default: /* PARAM_ACCESS_READ_ONLY */
        return PARAM_STATUS_READ_ONLY;
    }
    if (value_raw < d->min_raw || value_raw > d->max_raw) {
        return PARAM_STATUS_OUT_OF_RANGE;
    }
    p->raw[index] = value_raw;
    return PARAM_STATUS_OK;
}

void params_safety_cfg(const params_t *p, safety_cfg_t *cfg)
{
    /* Units from the DBC's scale (PARAMS_UNIT_CHECK above); the ranges are
     * non-negative, so the conversion to unsigned is exact. */
    const int32_t timeout_ms = PARAMS_TO_UNIT(CMD_TIMEOUT, p->raw[PARAM_CMD_TIMEOUT], 1000);
    cfg->current_limit_ma = PARAMS_TO_UNIT(CURRENT_LIMIT, p->raw[PARAM_CURRENT_LIMIT], 1000);
    cfg->cmd_timeout_ms = timeout_ms > 0 ? (uint32_t)timeout_ms : 0u;
    cfg->timeout_action = p->raw[PARAM_TIMEOUT_ACTION];
    /* the thresholds this robot's motor implies (safety.h, docs/robots.md §2) */
    const int32_t trip_mv = PARAMS_TO_UNIT(UNDERVOLTAGE_TRIP, p->raw[PARAM_UNDERVOLTAGE_TRIP], 1000);
    cfg->undervoltage_trip_mv = trip_mv > 0 ? (uint32_t)trip_mv : 0u;
    cfg->undervoltage_clear_mv = cfg->undervoltage_trip_mv + SAFETY_UNDERVOLTAGE_HYSTERESIS_MV;
    cfg->drive_check_ma = cfg->current_limit_ma > 0
                              ? (uint32_t)cfg->current_limit_ma * SAFETY_DRIVE_CHECK_NUM / SAFETY_DRIVE_CHECK_DEN
                              : (uint32_t)SAFETY_DRIVE_CHECK_OFF_MA;
    /* R (0.1 mOhm) x I (mA) / 10^4 = mV; both ranges are positive */
    cfg->drive_check_mv =
        (uint32_t)(((uint64_t)(uint32_t)p->raw[PARAM_MOTOR_RESISTANCE] * cfg->drive_check_ma + 5000u) / 10000u);
}
