/*
 * params.h - the firmware's parameters (docs/firmware.md §7): one const descriptor table
 * and the values in force.
 *
 * Every parameter is an int32 "raw" value, physical = raw x scale, with
 * exactly the scale of the DBC's multiplexed PARAM_REQUEST/PARAM_RESPONSE
 * signal value_<name> (proto/ddrive.dbc), and min/max equal to that signal's
 * range divided by its scale. The table in params.c is the only place the
 * defaults, ranges and write permissions are written down.
 *
 * Pure functions on caller-owned data; none may run in interrupt context
 * concurrently with a writer of the same params_t.
 */
#ifndef DDRIVE_PARAMS_H
#define DDRIVE_PARAMS_H

#include <stdbool.h>
#include <stdint.h>

#include "safety.h"
#include "wheel_ctl.h"

/* Parameter indices (PARAM_REQUEST `index`; the DBC's values). */
typedef enum {
    PARAM_NODE_ID = 0,
    PARAM_WHEEL_RADIUS = 1,
    PARAM_WHEEL_SEPARATION = 2,
    PARAM_ENCODER_CPR = 3,
    PARAM_MAX_LINEAR_SPEED = 4,
    PARAM_MAX_ANGULAR_SPEED = 5,
    PARAM_MAX_LINEAR_ACCEL = 6,
    PARAM_MAX_ANGULAR_ACCEL = 7,
    PARAM_SPEED_KP = 8,
    PARAM_SPEED_KI = 9,
    PARAM_CURRENT_LIMIT = 10,
    PARAM_CMD_TIMEOUT = 11,
    PARAM_TIMEOUT_ACTION = 12,
    PARAM_ODOM_PERIOD = 13,
    PARAM_HEARTBEAT_PERIOD = 14,
    PARAM_FIRMWARE_VERSION = 15,
    PARAM_COUNT = 16
} param_index_t;

/* PARAM_RESPONSE `status` (the DBC's values). */
typedef enum {
    PARAM_STATUS_OK = 0,
    PARAM_STATUS_UNKNOWN_INDEX = 1,
    PARAM_STATUS_OUT_OF_RANGE = 2,
    PARAM_STATUS_READ_ONLY = 3,
    PARAM_STATUS_NOT_IN_THIS_STATE = 4,
    PARAM_STATUS_NVM_ERROR = 5 /* used by the SAVE glue when nvm_save() fails */
} param_status_t;

/* Speed PI gains for the default robot: the wheel controller's tuning
 * (wheel_ctl.h; test_wheel_ctl and the step benchmark (docs/targets.md figure 6) check it). */
#define PARAMS_SPEED_KP_DEFAULT_RAW WHEEL_CTL_DEFAULT_KP_RAW
#define PARAMS_SPEED_KI_DEFAULT_RAW WHEEL_CTL_DEFAULT_KI_RAW

/* firmware_version: major << 16 | minor << 8 | patch. */
#define PARAMS_FIRMWARE_VERSION_MAJOR 0
#define PARAMS_FIRMWARE_VERSION_MINOR 1
#define PARAMS_FIRMWARE_VERSION_PATCH 0
#define PARAMS_FIRMWARE_VERSION_RAW                                                 \
    ((PARAMS_FIRMWARE_VERSION_MAJOR << 16) | (PARAMS_FIRMWARE_VERSION_MINOR << 8) | \
     PARAMS_FIRMWARE_VERSION_PATCH)

/* Write permission: a mask of (1u << safety_state_t). */
#define PARAMS_WRITABLE_IDLE (1u << SAFETY_STATE_IDLE)
#define PARAMS_WRITABLE_ANY ((1u << SAFETY_STATE_COUNT) - 1u)

/* One parameter's descriptor. */
typedef struct {
    uint8_t index;            /* PARAM_REQUEST index, == its position in the table */
    const char *name;         /* the DBC's value_<name> without "value_" */
    const char *unit;         /* the DBC signal's unit string ("" if none) */
    const char *scale;        /* physical = raw x scale, as the DBC writes the factor */
    int32_t default_raw;      /* value after params_defaults() */
    int32_t min_raw;          /* smallest writable / storable raw value */
    int32_t max_raw;          /* largest writable / storable raw value */
    uint8_t writable_states;  /* mask of (1u << safety_state_t) in which a write is allowed */
    bool read_only;           /* never writable; fixed at its default by the build */
} param_desc_t;

/* The values in force, raw, indexed by param_index_t. Always within the
 * table's ranges when only these functions write it. */
typedef struct {
    int32_t raw[PARAM_COUNT]; /* raw value per index */
} params_t;

/* Number of parameters (PARAM_COUNT): valid indices are 0..count-1. */
uint32_t params_count(void);

/* Descriptor of parameter index, or NULL for an unknown index. */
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

/* PARAM_REQUEST WRITE of value_raw to index in state `state`. Checks, in
 * this order: UNKNOWN_INDEX, READ_ONLY, NOT_IN_THIS_STATE, OUT_OF_RANGE (min_raw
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
