/* test_canq.c - CMocka tests of the SPSC CAN receive queue (firmware/src/canq.c). */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <string.h>

#include <cmocka.h>

#include "canq.h"

/* A frame whose every field encodes n, so order and content can be checked. */
static hal_can_frame_t frame_n(uint32_t n)
{
    hal_can_frame_t f;
    memset(&f, 0, sizeof f);
    f.id = (uint16_t)(n & 0x7FFu);
    f.dlc = (uint8_t)(n % 9u);
    for (unsigned i = 0; i < 8u; i++) {
        f.data[i] = (uint8_t)(n * 7u + i);
    }
    return f;
}

static void assert_frame_n(const hal_can_frame_t *f, uint32_t n)
{
    const hal_can_frame_t want = frame_n(n);
    assert_int_equal(f->id, want.id);
    assert_int_equal(f->dlc, want.dlc);
    assert_memory_equal(f->data, want.data, 8);
}

static int setup(void **state)
{
    static canq_t q;
    memset(&q, 0xA5, sizeof q); /* init must not rely on zeroed memory */
    canq_init(&q);
    *state = &q;
    return 0;
}

static void test_canq_pop_empty_returns_false(void **state)
{
    canq_t *q = *state;
    hal_can_frame_t f = frame_n(99u);
    assert_false(canq_pop(q, &f));
    assert_frame_n(&f, 99u); /* untouched */
    assert_int_equal(canq_count(q), 0);
    assert_false(canq_take_overrun(q));
}

static void test_canq_push_fill_to_capacity_accepts_all(void **state)
{
    canq_t *q = *state;
    for (uint32_t i = 0; i < CANQ_CAPACITY; i++) {
        hal_can_frame_t f = frame_n(i);
        assert_true(canq_push(q, &f));
        assert_int_equal(canq_count(q), i + 1u);
    }
    assert_int_equal(canq_drop_count(q), 0);
    assert_false(canq_take_overrun(q));
    for (uint32_t i = 0; i < CANQ_CAPACITY; i++) {
        hal_can_frame_t f;
        assert_true(canq_pop(q, &f));
        assert_frame_n(&f, i);
    }
    hal_can_frame_t f;
    assert_false(canq_pop(q, &f));
}

static void test_canq_push_full_drops_and_flags_overrun(void **state)
{
    canq_t *q = *state;
    for (uint32_t i = 0; i < CANQ_CAPACITY; i++) {
        hal_can_frame_t f = frame_n(i);
        assert_true(canq_push(q, &f));
    }
    for (uint32_t i = 0; i < 5u; i++) {
        hal_can_frame_t f = frame_n(1000u + i);
        assert_false(canq_push(q, &f));
    }
    assert_int_equal(canq_count(q), CANQ_CAPACITY);
    assert_int_equal(canq_drop_count(q), 5);
    assert_true(canq_take_overrun(q));
    assert_false(canq_take_overrun(q)); /* cleared by the take */

    /* The queued frames are the first CAPACITY, not the dropped ones. */
    for (uint32_t i = 0; i < CANQ_CAPACITY; i++) {
        hal_can_frame_t f;
        assert_true(canq_pop(q, &f));
        assert_frame_n(&f, i);
    }
    /* Room again: a push succeeds, no new overrun. */
    hal_can_frame_t f = frame_n(7u);
    assert_true(canq_push(q, &f));
    assert_false(canq_take_overrun(q));
}

static void test_canq_take_overrun_drop_after_take_reported_next_time(void **state)
{
    canq_t *q = *state;
    hal_can_frame_t f = frame_n(1u);
    for (uint32_t i = 0; i < CANQ_CAPACITY; i++) {
        assert_true(canq_push(q, &f));
    }
    assert_false(canq_push(q, &f));
    assert_true(canq_take_overrun(q));
    assert_false(canq_push(q, &f));
    assert_true(canq_take_overrun(q));
    assert_false(canq_take_overrun(q));
}

static void test_canq_push_pop_many_laps_keeps_order(void **state)
{
    canq_t *q = *state;
    uint32_t pushed = 0u, popped = 0u;
    /* Uneven batches walk the slot index around the ring many times. */
    for (uint32_t round = 0; round < 200u; round++) {
        const uint32_t n_push = 1u + (round * 7u) % CANQ_CAPACITY;
        for (uint32_t i = 0; i < n_push && canq_count(q) < CANQ_CAPACITY; i++) {
            hal_can_frame_t f = frame_n(pushed);
            assert_true(canq_push(q, &f));
            pushed++;
        }
        const uint32_t n_pop = 1u + (round * 5u) % CANQ_CAPACITY;
        for (uint32_t i = 0; i < n_pop; i++) {
            hal_can_frame_t f;
            if (!canq_pop(q, &f)) {
                break;
            }
            assert_frame_n(&f, popped);
            popped++;
        }
        assert_int_equal(canq_count(q), pushed - popped);
    }
    assert_true(pushed > 10u * CANQ_CAPACITY);
    assert_int_equal(canq_drop_count(q), 0);
}

static void test_canq_push_index_wrap_keeps_order_and_capacity(void **state)
{
    canq_t *q = *state;
    /* White box: put both free-running indices just below 2^32 so head wraps
     * while the queue is part full. */
    q->head = UINT32_MAX - 9u;
    q->tail = UINT32_MAX - 9u;
    for (uint32_t i = 0; i < CANQ_CAPACITY; i++) {
        hal_can_frame_t f = frame_n(i);
        assert_true(canq_push(q, &f));
        assert_int_equal(canq_count(q), i + 1u);
    }
    assert_true(q->head < 64u); /* it did wrap */
    hal_can_frame_t extra = frame_n(500u);
    assert_false(canq_push(q, &extra)); /* still full at exactly CAPACITY */
    assert_true(canq_take_overrun(q));
    for (uint32_t i = 0; i < CANQ_CAPACITY; i++) {
        hal_can_frame_t f;
        assert_true(canq_pop(q, &f));
        assert_frame_n(&f, i);
    }
    assert_int_equal(canq_count(q), 0);
    hal_can_frame_t f;
    assert_false(canq_pop(q, &f));
}

static void test_canq_take_overrun_drop_counter_wrap_still_flags(void **state)
{
    canq_t *q = *state;
    q->drops = UINT32_MAX;
    q->drops_seen = UINT32_MAX;
    hal_can_frame_t f = frame_n(3u);
    for (uint32_t i = 0; i < CANQ_CAPACITY; i++) {
        assert_true(canq_push(q, &f));
    }
    assert_false(canq_take_overrun(q));
    assert_false(canq_push(q, &f)); /* drops wraps to 0 */
    assert_int_equal(canq_drop_count(q), 0);
    assert_true(canq_take_overrun(q));
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test_setup(test_canq_pop_empty_returns_false, setup),
        cmocka_unit_test_setup(test_canq_push_fill_to_capacity_accepts_all, setup),
        cmocka_unit_test_setup(test_canq_push_full_drops_and_flags_overrun, setup),
        cmocka_unit_test_setup(test_canq_take_overrun_drop_after_take_reported_next_time, setup),
        cmocka_unit_test_setup(test_canq_push_pop_many_laps_keeps_order, setup),
        cmocka_unit_test_setup(test_canq_push_index_wrap_keeps_order_and_capacity, setup),
        cmocka_unit_test_setup(test_canq_take_overrun_drop_counter_wrap_still_flags, setup),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
