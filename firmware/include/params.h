/*
 * params.h - the firmware's parameters: the values in force and the rules for
 * changing them.
 *
 * Every fact about a parameter (index, unit, scale, range, default, when it is
 * writable) is declared once, in proto/ddrive.dbc: its multiplexed
 * PARAM_RESPONSE signal value_<name>. proto/gen_codec.py turns them into the
 * generated ddrive_params.h (build/gen): the param_index_t indices
 * PARAM_<NAME>, PARAM_<NAME>_{DEFAULT,MIN,MAX}_RAW, PARAM_<NAME>_SCALE_{NUM,DEN}
 * and the table ddrive_params_table. Every parameter is an int32 "raw" value,
 * physical = raw x scale in the DBC unit. No name or unit string is in flash.
 *
 * Pure functions on caller-owned data; none may run in interrupt context
 * concurrently with a writer of the same params_t.
 */
#ifndef DDRIVE_PARAMS_H
#define DDRIVE_PARAMS_H

#include <stdbool.h>
#include <stdint.h>

#include "ddrive_params.h"
#include "safety.h"

/* A parameter's raw value in the firmware's unit 1/per_unit of the DBC unit
 * (per_unit 1000: ms of a parameter in s), derived from the DBC's scale:
 * raw x SCALE_NUM x per_unit / SCALE_DEN. PARAMS_UNIT_CHECK(NAME, per_unit)
 * makes it a compile-time error when that is not an exact integer multiple of
 * raw, or when the range times it leaves int32, so a scale change in the DBC
 * either carries through or stops the build. */
#define PARAMS_RAW_PER_UNIT(name, per_unit) \
    ((PARAM_##name##_SCALE_NUM * (int64_t)(per_unit)) / PARAM_##name##_SCALE_DEN)
#define PARAMS_TO_UNIT(name, raw, per_unit) \
    ((int32_t)((raw) * PARAMS_RAW_PER_UNIT(name, per_unit)))
#define PARAMS_UNIT_CHECK(name, per_unit)                                               \
    typedef char params_unit_check_##name[                                              \
        ((PARAM_##name##_SCALE_NUM * (int64_t)(per_unit)) % PARAM_##name##_SCALE_DEN == 0 && \
         PARAMS_RAW_PER_UNIT(name, per_unit) >= 1 &&                                    \
         (int64_t)PARAM_##name##_MAX_RAW * PARAMS_RAW_PER_UNIT(name, per_unit) <= INT32_MAX && \
         (int64_t)PARAM_##name##_MIN_RAW * PARAMS_RAW_PER_UNIT(name, per_unit) >= INT32_MIN)  \
            ? 1 : -1]

/* Compile-time check that a parameter's raw step is exactly 1/per_unit of its
 * DBC unit, for code that takes the raw value as is in that unit. */
#define PARAMS_UNIT_IS(name, per_unit)                                        \
    typedef char params_unit_is_##name[(PARAM_##name##_SCALE_NUM * (int64_t)(per_unit) == \
                                        PARAM_##name##_SCALE_DEN) ? 1 : -1]

/* PARAM_RESPONSE `status` (the DBC's values). */
typedef enum {
    PARAM_STATUS_OK = 0,
    PARAM_STATUS_UNKNOWN_INDEX = 1,
    PARAM_STATUS_OUT_OF_RANGE = 2,
    PARAM_STATUS_READ_ONLY = 3,
    PARAM_STATUS_NOT_IN_THIS_STATE = 4,
    PARAM_STATUS_NVM_ERROR = 5 /* used by the SAVE glue when nvm_save() fails */
} param_status_t;

/* The values in force, raw, indexed by param_index_t. Always within the
 * table's ranges when only these functions write it. */
typedef struct {
    int32_t raw[PARAM_COUNT]; /* raw value per index */
} params_t;

/* Number of parameters (PARAM_COUNT): valid indices are 0..count-1. */
uint32_t params_count(void);

/* Table row (generated from the DBC) of parameter index, or NULL for an
 * unknown index. */
const param_desc_t *params_desc(uint32_t index);

/* Every parameter to its default (LOAD_DEFAULTS, or no valid store). */
void params_defaults(params_t *p);

/* Value in force of a known parameter, raw. idx must be < PARAM_COUNT (an
 * unknown index returns 0). For the firmware's own reads. */
int32_t params_get(const params_t *p, param_index_t idx);

/* PARAM_REQUEST READ: *value_raw = the value of index. Returns OK, or
 * UNKNOWN_INDEX (then *value_raw = 0). */
__attribute__((warn_unused_result))
param_status_t params_read(const params_t *p, uint32_t index, int32_t *value_raw);

/* When parameter index may be written (the DBC's ParamAccess); READ_ONLY for
 * an unknown index. */
param_access_t params_access(uint32_t index);

/* True when parameter index is known and never writable (fixed at its default
 * by the build: firmware_version). */
bool params_read_only(uint32_t index);

/* PARAM_REQUEST WRITE of value_raw to index in state `state`. Checks, in
 * this order: UNKNOWN_INDEX, READ_ONLY, NOT_IN_THIS_STATE (access IDLE outside
 * SAFETY_STATE_IDLE), OUT_OF_RANGE (min_raw
 * <= value_raw <= max_raw); the first that fails is returned and the old value
 * stays. Returns OK when the value was stored. */
__attribute__((warn_unused_result))
param_status_t params_set(params_t *p, uint32_t index, int32_t value_raw, safety_state_t state);

/* True when index is known and min_raw <= value_raw <= max_raw (the check
 * NVM loading applies to each value of a stored set). */
bool params_value_in_range(uint32_t index, int32_t value_raw);

/* The safety module's configuration from the values in force. */
void params_safety_cfg(const params_t *p, safety_cfg_t *cfg);

#endif /* DDRIVE_PARAMS_H */
