/*
 * test_lockstep.c - sim/lockstep.c without a socket: which frames are grants,
 * what is ignored and counted, the pending queue's order and growth, the end
 * of a grant, and SIM_CLOCK's bytes (checked against the DBC's layout).
 */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <string.h>

#include <cmocka.h>

#include "ddrive_can.h"
#include "golden.h"
#include "lockstep.h"

static hal_can_frame_t sim_step(uint8_t node, uint16_t steps, uint8_t seq)
{
    hal_can_frame_t f = { .id = (uint16_t)(node << 5 | 0x1Du), .dlc = 3, .data = { 0 } };
    f.data[0] = (uint8_t)(steps & 0xFFu);
    f.data[1] = (uint8_t)(steps >> 8);
    f.data[2] = seq;
    return f;
}

static void test_lockstep_take_own_and_broadcast_grant(void **state)
{
    (void)state;
    lockstep_t ls;
    lockstep_init(&ls, true);
    hal_can_frame_t f = sim_step(2, 20, 7);
    assert_true(lockstep_take(&ls, &f, 2));
    assert_int_equal(ls.remaining, 20);
    assert_int_equal(ls.last_seq, 7);
    f = sim_step(0, 300, 8); /* 0x01D: every lockstepped simulator */
    assert_true(lockstep_take(&ls, &f, 2));
    assert_int_equal(ls.remaining, 320);
    assert_int_equal(ls.grants, 2);
    lockstep_free(&ls);
}

static void test_lockstep_take_other_frames_not_taken(void **state)
{
    (void)state;
    lockstep_t ls;
    lockstep_init(&ls, true);
    hal_can_frame_t f = sim_step(3, 20, 0); /* another node's grant */
    assert_false(lockstep_take(&ls, &f, 2));
    f.id = 2u << 5 | 0x04u; /* CMD_VELOCITY */
    assert_false(lockstep_take(&ls, &f, 2));
    assert_int_equal(ls.remaining, 0);
    assert_int_equal(ls.ignored_zero + ls.ignored_off, 0);
    lockstep_free(&ls);
}

static void test_lockstep_take_zero_steps_ignored_counted(void **state)
{
    (void)state;
    lockstep_t ls;
    lockstep_init(&ls, true);
    hal_can_frame_t f = sim_step(1, 0, 0);
    assert_true(lockstep_take(&ls, &f, 1));
    f = sim_step(1, 5, 0);
    f.dlc = 2;
    assert_true(lockstep_take(&ls, &f, 1));
    assert_int_equal(ls.remaining, 0);
    assert_int_equal(ls.ignored_zero, 2);
    assert_int_equal(ls.grants, 0);
    lockstep_free(&ls);
}

static void test_lockstep_take_without_lockstep_ignored_counted(void **state)
{
    (void)state;
    lockstep_t ls;
    lockstep_init(&ls, false);
    hal_can_frame_t f = sim_step(1, 10, 0);
    assert_true(lockstep_take(&ls, &f, 1)); /* taken: it never reaches the firmware */
    assert_int_equal(ls.remaining, 0);
    assert_int_equal(ls.ignored_off, 1);
    lockstep_free(&ls);
}

static void test_lockstep_step_done_true_on_last_step_only(void **state)
{
    (void)state;
    lockstep_t ls;
    lockstep_init(&ls, true);
    assert_false(lockstep_step_done(&ls)); /* no grant: nothing to end */
    hal_can_frame_t f = sim_step(1, 3, 0);
    assert_true(lockstep_take(&ls, &f, 1));
    assert_false(lockstep_step_done(&ls));
    assert_false(lockstep_step_done(&ls));
    assert_true(lockstep_step_done(&ls));
    assert_int_equal(ls.remaining, 0);
    lockstep_free(&ls);
}

static void test_lockstep_encode_clock_matches_dbc_layout(void **state)
{
    (void)state;
    hal_can_frame_t f;
    lockstep_encode_clock(5, 0x0102030405060708ull, &f);
    assert_int_equal(f.id, 5u << 5 | 0x1Eu);
    assert_int_equal(f.dlc, DDRIVE_CAN_SIM_CLOCK_LENGTH);
    const uint8_t want[8] = { 0x08, 0x07, 0x06, 0x05, 0x04, 0x03, 0x02, 0x01 }; /* little endian */
    assert_memory_equal(f.data, want, 8);
    struct ddrive_can_sim_clock_t m;
    assert_int_equal(ddrive_can_sim_clock_unpack(&m, f.data, f.dlc), 0);
    assert_true(m.time_us == 0x0102030405060708ull);
}

static void test_lockstep_encode_clock_golden_matches_cantools(void **state)
{
    (void)state;
    for (size_t i = 0; i < GOLDEN_SIM_CLOCK_N; i++) {
        const golden_sim_clock_t *g = &golden_sim_clock[i];
        hal_can_frame_t f;
        lockstep_encode_clock(g->node_id, (uint64_t)g->time_us, &f);
        assert_int_equal(f.id, g->id);
        assert_int_equal(f.dlc, g->dlc);
        assert_memory_equal(f.data, g->data, 8);
    }
}

static void test_lockstep_take_golden_sim_step_matches_cantools(void **state)
{
    (void)state;
    for (size_t i = 0; i < GOLDEN_SIM_STEP_N; i++) {
        const golden_sim_step_t *g = &golden_sim_step[i];
        lockstep_t ls;
        lockstep_init(&ls, true);
        hal_can_frame_t f = { .id = g->id, .dlc = g->dlc, .data = { 0 } };
        memcpy(f.data, g->data, 8);
        assert_true(lockstep_take(&ls, &f, g->node_id));
        assert_int_equal(ls.remaining, (uint32_t)g->steps);
        assert_int_equal(ls.ignored_zero, g->steps == 0 ? 1 : 0);
        if (g->steps != 0)
            assert_int_equal(ls.last_seq, (uint8_t)g->seq);
        lockstep_free(&ls);
    }
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_lockstep_take_own_and_broadcast_grant),
        cmocka_unit_test(test_lockstep_take_other_frames_not_taken),
        cmocka_unit_test(test_lockstep_take_zero_steps_ignored_counted),
        cmocka_unit_test(test_lockstep_take_without_lockstep_ignored_counted),
        cmocka_unit_test(test_lockstep_step_done_true_on_last_step_only),
        cmocka_unit_test(test_lockstep_encode_clock_matches_dbc_layout),
        cmocka_unit_test(test_lockstep_encode_clock_golden_matches_cantools),
        cmocka_unit_test(test_lockstep_take_golden_sim_step_matches_cantools),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
