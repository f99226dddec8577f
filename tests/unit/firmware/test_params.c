/*
 * test_params.c - the read/write rules of docs/firmware.md over the parameter table.
 * Defaults, ranges and access are the DBC's (build/gen/ddrive_params.h, generated
 * from proto/ddrive.dbc): nothing here restates them.
 */
#include <limits.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <string.h>

#include <cmocka.h>

#include "params.h"

#define N ((uint32_t)PARAM_COUNT)

/* Physical value (DBC unit) of raw value `raw` of parameter i, in double. */
#define PHYS(name, raw) ((double)(raw) * PARAM_##name##_SCALE_NUM / PARAM_##name##_SCALE_DEN)

static const param_desc_t *desc(uint32_t i)
{
    const param_desc_t *d = params_desc(i);
    assert_non_null(d);
    return d;
}

static void test_params_count_matches_dbc(void **state)
{
    (void)state;
    assert_int_equal(params_count(), PARAM_COUNT);
    assert_true(PARAM_COUNT >= 16);
}

static void test_params_desc_table_consistent(void **state)
{
    (void)state;
    for (uint32_t i = 0; i < N; i++) {
        const param_desc_t *d = desc(i);
        assert_true(d->min_raw <= d->default_raw && d->default_raw <= d->max_raw);
        assert_true(params_access(i) <= PARAM_ACCESS_STOPPED);
        assert_int_equal(params_read_only(i), params_access(i) == PARAM_ACCESS_READ_ONLY);
    }
    /* the rules docs/firmware.md sets, read from the DBC's ParamAccess */
    assert_int_equal(params_access(PARAM_NODE_ID), PARAM_ACCESS_IDLE);
    assert_int_equal(params_access(PARAM_WHEEL_RADIUS), PARAM_ACCESS_IDLE);
    assert_int_equal(params_access(PARAM_FIRMWARE_VERSION), PARAM_ACCESS_READ_ONLY);
    assert_int_equal(params_access(PARAM_UNDERVOLTAGE_TRIP), PARAM_ACCESS_STOPPED);
    assert_int_equal(params_access(PARAM_E2E_MODE), PARAM_ACCESS_STOPPED);
    assert_false(params_read_only(N));
}

static void test_params_desc_unknown_index_null(void **state)
{
    (void)state;
    assert_null(params_desc(N));
    assert_null(params_desc(255));
    assert_null(params_desc(UINT32_MAX));
}

static void test_params_defaults_match_dbc(void **state)
{
    (void)state;
    params_t p;
    memset(&p, 0x5A, sizeof p);
    params_defaults(&p);
    for (uint32_t i = 0; i < N; i++) {
        const int32_t def = desc(i)->default_raw;
        assert_int_equal(p.raw[i], def);
        assert_int_equal(params_get(&p, (param_index_t)i), def);
        int32_t v = -1;
        assert_int_equal(params_read(&p, i, &v), PARAM_STATUS_OK);
        assert_int_equal(v, def);
    }
    assert_int_equal(p.raw[PARAM_CMD_TIMEOUT], PARAM_CMD_TIMEOUT_DEFAULT_RAW);
}

static void test_params_status_values_match_dbc(void **state)
{
    (void)state;
    /* VAL_ 41 status 0 "OK" 1 "UNKNOWN_INDEX" 2 "OUT_OF_RANGE" 3 "READ_ONLY"
     * 4 "NOT_IN_THIS_STATE" 5 "NVM_ERROR" */
    assert_int_equal(PARAM_STATUS_OK, 0);
    assert_int_equal(PARAM_STATUS_UNKNOWN_INDEX, 1);
    assert_int_equal(PARAM_STATUS_OUT_OF_RANGE, 2);
    assert_int_equal(PARAM_STATUS_READ_ONLY, 3);
    assert_int_equal(PARAM_STATUS_NOT_IN_THIS_STATE, 4);
    assert_int_equal(PARAM_STATUS_NVM_ERROR, 5);
}

static void test_params_read_unknown_index_unknown(void **state)
{
    (void)state;
    params_t p;
    params_defaults(&p);
    int32_t v = 77;
    assert_int_equal(params_read(&p, N, &v), PARAM_STATUS_UNKNOWN_INDEX);
    assert_int_equal(v, 0);
    assert_int_equal(params_get(&p, (param_index_t)N), 0);
}

static void test_params_set_bounds_inclusive_ok(void **state)
{
    (void)state;
    params_t p;
    params_defaults(&p);
    for (uint32_t i = 0; i < N; i++) {
        const param_desc_t *d = desc(i);
        if (params_access(i) == PARAM_ACCESS_READ_ONLY) {
            continue;
        }
        assert_int_equal(params_set(&p, i, d->min_raw, SAFETY_STATE_IDLE), PARAM_STATUS_OK);
        assert_int_equal(p.raw[i], d->min_raw);
        assert_int_equal(params_set(&p, i, d->max_raw, SAFETY_STATE_IDLE), PARAM_STATUS_OK);
        assert_int_equal(p.raw[i], d->max_raw);
    }
}

static void test_params_set_out_of_range_keeps_old(void **state)
{
    (void)state;
    params_t p;
    params_defaults(&p);
    for (uint32_t i = 0; i < N; i++) {
        const param_desc_t *d = desc(i);
        if (params_access(i) == PARAM_ACCESS_READ_ONLY) {
            continue;
        }
        const int32_t bad[] = {d->min_raw - 1, d->max_raw + 1, INT32_MIN, INT32_MAX};
        for (size_t k = 0; k < sizeof bad / sizeof bad[0]; k++) {
            if (bad[k] >= d->min_raw && bad[k] <= d->max_raw) {
                continue;
            }
            assert_int_equal(params_set(&p, i, bad[k], SAFETY_STATE_IDLE),
                             PARAM_STATUS_OUT_OF_RANGE);
            assert_int_equal(p.raw[i], d->default_raw);
        }
    }
}

static void test_params_set_unknown_index_unknown(void **state)
{
    (void)state;
    params_t p, before;
    params_defaults(&p);
    before = p;
    assert_int_equal(params_set(&p, N, 1, SAFETY_STATE_IDLE), PARAM_STATUS_UNKNOWN_INDEX);
    assert_int_equal(params_set(&p, 255, 1, SAFETY_STATE_IDLE), PARAM_STATUS_UNKNOWN_INDEX);
    assert_memory_equal(&p, &before, sizeof p);
}

static void test_params_set_firmware_version_read_only(void **state)
{
    (void)state;
    params_t p;
    params_defaults(&p);
    for (int st = 0; st < SAFETY_STATE_COUNT; st++) {
        assert_int_equal(params_set(&p, PARAM_FIRMWARE_VERSION, PARAM_FIRMWARE_VERSION_DEFAULT_RAW + 1,
                                    (safety_state_t)st),
                         PARAM_STATUS_READ_ONLY);
        /* read-only wins over out of range */
        assert_int_equal(params_set(&p, PARAM_FIRMWARE_VERSION, -1, (safety_state_t)st),
                         PARAM_STATUS_READ_ONLY);
    }
    assert_int_equal(p.raw[PARAM_FIRMWARE_VERSION], PARAM_FIRMWARE_VERSION_DEFAULT_RAW);
}

static void test_params_set_idle_only_other_states_rejected(void **state)
{
    (void)state;
    const safety_state_t others[] = {SAFETY_STATE_BOOT, SAFETY_STATE_ACTIVE, SAFETY_STATE_FAULT,
                                     SAFETY_STATE_ESTOP, (safety_state_t)5, (safety_state_t)200};
    params_t p;
    params_defaults(&p);
    uint32_t seen = 0;
    for (uint32_t i = 0; i < N; i++) {
        const param_desc_t *d = desc(i);
        if (params_access(i) != PARAM_ACCESS_IDLE) {
            continue;
        }
        seen++;
        for (size_t k = 0; k < sizeof others / sizeof others[0]; k++) {
            assert_int_equal(params_set(&p, i, d->min_raw, others[k]),
                             PARAM_STATUS_NOT_IN_THIS_STATE);
            /* the state check comes before the range check */
            assert_int_equal(params_set(&p, i, d->max_raw + 1, others[k]),
                             PARAM_STATUS_NOT_IN_THIS_STATE);
            assert_int_equal(p.raw[i], d->default_raw);
        }
        assert_int_equal(params_set(&p, i, d->min_raw, SAFETY_STATE_IDLE), PARAM_STATUS_OK);
    }
    assert_true(seen >= 4); /* node_id and the geometry */
}

/* ParamAccess STOPPED (the protection parameters): refused while the motors may be driven
 * (ACTIVE, CALIBRATING, BOOT, a bad state), taken in IDLE, FAULT and ESTOP, so a trip that
 * faults the robot at once can be set right from FAULT (docs/firmware.md §7). */
static void test_params_set_stopped_params_only_with_motors_off(void **state)
{
    (void)state;
    const safety_state_t driven[] = {SAFETY_STATE_BOOT, SAFETY_STATE_ACTIVE, SAFETY_STATE_CALIBRATING,
                                     (safety_state_t)200};
    const safety_state_t stopped[] = {SAFETY_STATE_IDLE, SAFETY_STATE_FAULT, SAFETY_STATE_ESTOP};
    params_t p;
    params_defaults(&p);
    uint32_t seen = 0;
    for (uint32_t i = 0; i < N; i++) {
        const param_desc_t *d = desc(i);
        if (params_access(i) != PARAM_ACCESS_STOPPED) {
            continue;
        }
        seen++;
        for (size_t k = 0; k < sizeof driven / sizeof driven[0]; k++) {
            assert_int_equal(params_set(&p, i, d->min_raw, driven[k]), PARAM_STATUS_NOT_IN_THIS_STATE);
            assert_int_equal(p.raw[i], d->default_raw);
        }
        for (size_t k = 0; k < sizeof stopped / sizeof stopped[0]; k++) {
            assert_int_equal(params_set(&p, i, d->max_raw + 1, stopped[k]), PARAM_STATUS_OUT_OF_RANGE);
            assert_int_equal(params_set(&p, i, d->default_raw, stopped[k]), PARAM_STATUS_OK);
        }
    }
    assert_true(seen >= 6); /* current_limit, cmd_timeout, timeout_action, undervoltage_trip, e2e_* */
}

static void test_params_set_any_state_params_every_state_ok(void **state)
{
    (void)state;
    params_t p;
    params_defaults(&p);
    for (uint32_t i = 0; i < N; i++) {
        const param_desc_t *d = desc(i);
        if (params_access(i) != PARAM_ACCESS_ANY) {
            continue;
        }
        for (int st = 0; st < SAFETY_STATE_COUNT; st++) {
            int32_t v = d->min_raw + (int32_t)(st % (d->max_raw - d->min_raw + 1));
            assert_int_equal(params_set(&p, i, v, (safety_state_t)st), PARAM_STATUS_OK);
            assert_int_equal(params_get(&p, (param_index_t)i), v);
        }
    }
}

static void test_params_value_in_range_matches_table(void **state)
{
    (void)state;
    for (uint32_t i = 0; i < N; i++) {
        const param_desc_t *d = desc(i);
        assert_true(params_value_in_range(i, d->min_raw));
        assert_true(params_value_in_range(i, d->max_raw));
        assert_false(params_value_in_range(i, d->min_raw - 1));
        assert_false(params_value_in_range(i, d->max_raw + 1));
    }
    assert_false(params_value_in_range(N, 0));
}

static void test_params_safety_cfg_units_from_dbc_scale(void **state)
{
    (void)state;
    params_t p;
    params_defaults(&p);
    safety_cfg_t cfg;
    params_safety_cfg(&p, &cfg);
    /* mA and ms from the DBC's scale, computed here in double */
    assert_int_equal(cfg.current_limit_ma,
                     (int32_t)(PHYS(CURRENT_LIMIT, PARAM_CURRENT_LIMIT_DEFAULT_RAW) * 1000.0 + 0.5));
    assert_int_equal(cfg.cmd_timeout_ms,
                     (uint32_t)(PHYS(CMD_TIMEOUT, PARAM_CMD_TIMEOUT_DEFAULT_RAW) * 1000.0 + 0.5));
    assert_int_equal(cfg.timeout_action, SAFETY_TIMEOUT_ACTION_STOP);
    /* protection parameters: never while driven (the DBC's ParamAccess STOPPED) */
    assert_int_equal(params_set(&p, PARAM_CMD_TIMEOUT, 0, SAFETY_STATE_ACTIVE), PARAM_STATUS_NOT_IN_THIS_STATE);
    assert_int_equal(params_set(&p, PARAM_CMD_TIMEOUT, 0, SAFETY_STATE_IDLE), PARAM_STATUS_OK);
    assert_int_equal(params_set(&p, PARAM_TIMEOUT_ACTION, 1, SAFETY_STATE_IDLE), PARAM_STATUS_OK);
    assert_int_equal(params_set(&p, PARAM_CURRENT_LIMIT, PARAM_CURRENT_LIMIT_MAX_RAW,
                                SAFETY_STATE_IDLE), PARAM_STATUS_OK);
    params_safety_cfg(&p, &cfg);
    assert_int_equal(cfg.current_limit_ma,
                     (int32_t)(PHYS(CURRENT_LIMIT, PARAM_CURRENT_LIMIT_MAX_RAW) * 1000.0 + 0.5));
    assert_int_equal(cfg.cmd_timeout_ms, 0);
    assert_int_equal(cfg.timeout_action, SAFETY_TIMEOUT_ACTION_COAST);
}

static void test_params_safety_cfg_thresholds_follow_the_motor(void **state)
{
    (void)state;
    params_t p;
    params_defaults(&p);
    safety_cfg_t cfg;
    /* a 24 V robot: 2 ohm, 8.4 A limit, 21 V trip (robots/heavy.ini's figures) */
    assert_int_equal(params_set(&p, PARAM_MOTOR_RESISTANCE, (int32_t)(2.0 / PHYS(MOTOR_RESISTANCE, 1) + 0.5),
                                SAFETY_STATE_IDLE), PARAM_STATUS_OK);
    assert_int_equal(params_set(&p, PARAM_CURRENT_LIMIT, (int32_t)(8.4 / PHYS(CURRENT_LIMIT, 1) + 0.5),
                                SAFETY_STATE_IDLE), PARAM_STATUS_OK);
    assert_int_equal(params_set(&p, PARAM_UNDERVOLTAGE_TRIP, (int32_t)(21.0 / PHYS(UNDERVOLTAGE_TRIP, 1) + 0.5),
                                SAFETY_STATE_IDLE), PARAM_STATUS_OK);
    params_safety_cfg(&p, &cfg);
    assert_int_equal(cfg.undervoltage_trip_mv, 21000);
    assert_int_equal(cfg.undervoltage_clear_mv, 21500);   /* 0.5 V above */
    assert_int_equal(cfg.drive_check_ma, 8400 * 3 / 8);   /* 3/8 of the limit */
    assert_int_equal(cfg.drive_check_mv, 2 * 8400 * 3 / 8); /* R x it */
    /* the limiter off: a fixed 1.5 A */
    assert_int_equal(params_set(&p, PARAM_CURRENT_LIMIT, 0, SAFETY_STATE_IDLE), PARAM_STATUS_OK);
    params_safety_cfg(&p, &cfg);
    assert_int_equal(cfg.drive_check_ma, 1500);
    assert_int_equal(cfg.drive_check_mv, 3000);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_params_count_matches_dbc),
        cmocka_unit_test(test_params_safety_cfg_thresholds_follow_the_motor),
        cmocka_unit_test(test_params_desc_table_consistent),
        cmocka_unit_test(test_params_desc_unknown_index_null),
        cmocka_unit_test(test_params_defaults_match_dbc),
        cmocka_unit_test(test_params_status_values_match_dbc),
        cmocka_unit_test(test_params_read_unknown_index_unknown),
        cmocka_unit_test(test_params_set_bounds_inclusive_ok),
        cmocka_unit_test(test_params_set_out_of_range_keeps_old),
        cmocka_unit_test(test_params_set_unknown_index_unknown),
        cmocka_unit_test(test_params_set_firmware_version_read_only),
        cmocka_unit_test(test_params_set_idle_only_other_states_rejected),
        cmocka_unit_test(test_params_set_stopped_params_only_with_motors_off),
        cmocka_unit_test(test_params_set_any_state_params_every_state_ok),
        cmocka_unit_test(test_params_value_in_range_matches_table),
        cmocka_unit_test(test_params_safety_cfg_units_from_dbc_scale),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
