/*
 * test_params.c - the parameter table against the team brief's table (raw
 * units of proto/ddrive.dbc), and the read/write rules of docs/firmware.md §7, §9.
 */
#include <limits.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <string.h>

#include <cmocka.h>

#include "params.h"

#define IDLE_ONLY (1u << SAFETY_STATE_IDLE)
#define ANY_STATE 0x1Fu

/* The brief's table, written out independently of params.c. */
static const struct {
    const char *name;
    int32_t def, min, max;
    unsigned writable; /* state mask; 0 = read-only */
} expected[16] = {
    {"node_id", 1, 1, 62, IDLE_ONLY},
    {"wheel_radius", 50000, 5000, 500000, IDLE_ONLY},
    {"wheel_separation", 200000, 20000, 2000000, IDLE_ONLY},
    {"encoder_cpr", 1920, 16, 1000000, IDLE_ONLY},
    {"max_linear_speed", 1500, 0, 10000, ANY_STATE},
    {"max_angular_speed", 6000, 0, 30000, ANY_STATE},
    {"max_linear_accel", 2000, 0, 100000, ANY_STATE},
    {"max_angular_accel", 10000, 0, 500000, ANY_STATE},
    {"speed_kp", 3000, 0, 100000, ANY_STATE},
    {"speed_ki", 15000, 0, 1000000, ANY_STATE},
    {"current_limit", 4000, 0, 30000, ANY_STATE},
    {"cmd_timeout", 250, 0, 60000, ANY_STATE},
    {"timeout_action", 0, 0, 1, ANY_STATE},
    {"odom_period", 20, 1, 1000, ANY_STATE},
    {"heartbeat_period", 100, 10, 10000, ANY_STATE},
    {"firmware_version", 0x000100, 0, 16777215, 0},
};

static void test_params_count_sixteen(void **state)
{
    (void)state;
    assert_int_equal(params_count(), 16);
    assert_int_equal(PARAM_COUNT, 16);
}

static void test_params_desc_table_matches_brief(void **state)
{
    (void)state;
    for (uint32_t i = 0; i < 16; i++) {
        const param_desc_t *d = params_desc(i);
        assert_non_null(d);
        assert_int_equal(d->index, i);
        assert_string_equal(d->name, expected[i].name);
        assert_int_equal(d->min_raw, expected[i].min);
        assert_int_equal(d->max_raw, expected[i].max);
        assert_true(d->min_raw <= d->default_raw && d->default_raw <= d->max_raw);
        if (expected[i].writable == 0) {
            assert_true(d->read_only);
        } else {
            assert_false(d->read_only);
            assert_int_equal(d->writable_states, expected[i].writable);
        }
        assert_non_null(d->unit);
        assert_non_null(d->scale);
    }
}

static void test_params_desc_unknown_index_null(void **state)
{
    (void)state;
    assert_null(params_desc(16));
    assert_null(params_desc(255));
    assert_null(params_desc(UINT32_MAX));
}

static void test_params_defaults_match_brief(void **state)
{
    (void)state;
    params_t p;
    memset(&p, 0x5A, sizeof p);
    params_defaults(&p);
    for (uint32_t i = 0; i < 16; i++) {
        assert_int_equal(p.raw[i], expected[i].def);
        assert_int_equal(params_get(&p, (param_index_t)i), expected[i].def);
        int32_t v = -1;
        assert_int_equal(params_read(&p, i, &v), PARAM_STATUS_OK);
        assert_int_equal(v, expected[i].def);
    }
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
    assert_int_equal(params_read(&p, 16, &v), PARAM_STATUS_UNKNOWN_INDEX);
    assert_int_equal(v, 0);
    assert_int_equal(params_get(&p, (param_index_t)16), 0);
}

static void test_params_set_bounds_inclusive_ok(void **state)
{
    (void)state;
    params_t p;
    params_defaults(&p);
    for (uint32_t i = 0; i < 15; i++) {
        assert_int_equal(params_set(&p, i, expected[i].min, SAFETY_STATE_IDLE), PARAM_STATUS_OK);
        assert_int_equal(p.raw[i], expected[i].min);
        assert_int_equal(params_set(&p, i, expected[i].max, SAFETY_STATE_IDLE), PARAM_STATUS_OK);
        assert_int_equal(p.raw[i], expected[i].max);
    }
}

static void test_params_set_out_of_range_keeps_old(void **state)
{
    (void)state;
    params_t p;
    params_defaults(&p);
    for (uint32_t i = 0; i < 15; i++) {
        const int32_t bad[] = {expected[i].min - 1, expected[i].max + 1, INT32_MIN, INT32_MAX};
        for (size_t k = 0; k < sizeof bad / sizeof bad[0]; k++) {
            assert_int_equal(params_set(&p, i, bad[k], SAFETY_STATE_IDLE),
                             PARAM_STATUS_OUT_OF_RANGE);
            assert_int_equal(p.raw[i], expected[i].def);
        }
    }
}

static void test_params_set_unknown_index_unknown(void **state)
{
    (void)state;
    params_t p, before;
    params_defaults(&p);
    before = p;
    assert_int_equal(params_set(&p, 16, 1, SAFETY_STATE_IDLE), PARAM_STATUS_UNKNOWN_INDEX);
    assert_int_equal(params_set(&p, 255, 1, SAFETY_STATE_IDLE), PARAM_STATUS_UNKNOWN_INDEX);
    assert_memory_equal(&p, &before, sizeof p);
}

static void test_params_set_firmware_version_read_only(void **state)
{
    (void)state;
    params_t p;
    params_defaults(&p);
    for (int st = 0; st < SAFETY_STATE_COUNT; st++) {
        assert_int_equal(params_set(&p, PARAM_FIRMWARE_VERSION, 0x000200, (safety_state_t)st),
                         PARAM_STATUS_READ_ONLY);
        /* read-only wins over out of range */
        assert_int_equal(params_set(&p, PARAM_FIRMWARE_VERSION, -1, (safety_state_t)st),
                         PARAM_STATUS_READ_ONLY);
    }
    assert_int_equal(p.raw[PARAM_FIRMWARE_VERSION], 0x000100);
}

static void test_params_set_idle_only_other_states_rejected(void **state)
{
    (void)state;
    const safety_state_t others[] = {SAFETY_STATE_BOOT, SAFETY_STATE_ACTIVE, SAFETY_STATE_FAULT,
                                     SAFETY_STATE_ESTOP, (safety_state_t)5, (safety_state_t)200};
    params_t p;
    params_defaults(&p);
    for (uint32_t i = 0; i < 4; i++) {
        for (size_t k = 0; k < sizeof others / sizeof others[0]; k++) {
            assert_int_equal(params_set(&p, i, expected[i].min, others[k]),
                             PARAM_STATUS_NOT_IN_THIS_STATE);
            /* the state check comes before the range check */
            assert_int_equal(params_set(&p, i, expected[i].max + 1, others[k]),
                             PARAM_STATUS_NOT_IN_THIS_STATE);
            assert_int_equal(p.raw[i], expected[i].def);
        }
        assert_int_equal(params_set(&p, i, expected[i].min, SAFETY_STATE_IDLE), PARAM_STATUS_OK);
    }
}

static void test_params_set_any_state_params_every_state_ok(void **state)
{
    (void)state;
    params_t p;
    params_defaults(&p);
    for (uint32_t i = 4; i < 15; i++) {
        for (int st = 0; st < SAFETY_STATE_COUNT; st++) {
            int32_t v = expected[i].min + st % (expected[i].max - expected[i].min + 1);
            assert_int_equal(params_set(&p, i, v, (safety_state_t)st), PARAM_STATUS_OK);
            assert_int_equal(params_get(&p, (param_index_t)i), v);
        }
    }
}

static void test_params_value_in_range_matches_table(void **state)
{
    (void)state;
    for (uint32_t i = 0; i < 16; i++) {
        assert_true(params_value_in_range(i, expected[i].min));
        assert_true(params_value_in_range(i, expected[i].max));
        assert_false(params_value_in_range(i, expected[i].min - 1));
        assert_false(params_value_in_range(i, expected[i].max + 1));
    }
    assert_false(params_value_in_range(16, 0));
}

static void test_params_safety_cfg_raw_units_ma_ms(void **state)
{
    (void)state;
    params_t p;
    params_defaults(&p);
    safety_cfg_t cfg;
    params_safety_cfg(&p, &cfg);
    assert_int_equal(cfg.current_limit_ma, 4000);     /* 4.0 A */
    assert_int_equal(cfg.cmd_timeout_ms, 250);        /* 0.25 s */
    assert_int_equal(cfg.timeout_action, SAFETY_TIMEOUT_ACTION_STOP);
    assert_int_equal(params_set(&p, PARAM_CMD_TIMEOUT, 0, SAFETY_STATE_ACTIVE), PARAM_STATUS_OK);
    assert_int_equal(params_set(&p, PARAM_TIMEOUT_ACTION, 1, SAFETY_STATE_ACTIVE), PARAM_STATUS_OK);
    assert_int_equal(params_set(&p, PARAM_CURRENT_LIMIT, 30000, SAFETY_STATE_ACTIVE),
                     PARAM_STATUS_OK);
    params_safety_cfg(&p, &cfg);
    assert_int_equal(cfg.current_limit_ma, 30000);
    assert_int_equal(cfg.cmd_timeout_ms, 0);
    assert_int_equal(cfg.timeout_action, SAFETY_TIMEOUT_ACTION_COAST);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_params_count_sixteen),
        cmocka_unit_test(test_params_desc_table_matches_brief),
        cmocka_unit_test(test_params_desc_unknown_index_null),
        cmocka_unit_test(test_params_defaults_match_brief),
        cmocka_unit_test(test_params_status_values_match_dbc),
        cmocka_unit_test(test_params_read_unknown_index_unknown),
        cmocka_unit_test(test_params_set_bounds_inclusive_ok),
        cmocka_unit_test(test_params_set_out_of_range_keeps_old),
        cmocka_unit_test(test_params_set_unknown_index_unknown),
        cmocka_unit_test(test_params_set_firmware_version_read_only),
        cmocka_unit_test(test_params_set_idle_only_other_states_rejected),
        cmocka_unit_test(test_params_set_any_state_params_every_state_ok),
        cmocka_unit_test(test_params_value_in_range_matches_table),
        cmocka_unit_test(test_params_safety_cfg_raw_units_ma_ms),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
