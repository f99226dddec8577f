/*
 * test_board.c - the Cortex-M board's HAL (firmware/board/cortex-m/hal_board.c),
 * compiled for the host against registers that are plain variables here: the
 * current sense's ends read as over-range, so a saturated sense always trips
 * (issue 22 defect 16: the sense spans +-16.4 A, the trip may be set to 30 A).
 */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>

#include <cmocka.h>

#include "../../../firmware/board/cortex-m/hal_board.c" /* its hal_* replace the fake's */

#include "params.h"
#include "safety.h"

static uint32_t adc[HAL_SIDE_COUNT];

static void test_hal_current_read_ma_saturated_sense_trips_at_any_limit(void **state)
{
    (void)state;
    hal_t hal = { 0 };
    hal.adc_current[HAL_SIDE_LEFT] = &adc[HAL_SIDE_LEFT];
    hal.adc_current[HAL_SIDE_RIGHT] = &adc[HAL_SIDE_RIGHT];
    adc[HAL_SIDE_LEFT] = BOARD_CURRENT_ZERO_LSB + 500; /* 4 A */
    assert_int_equal(hal_current_read_ma(&hal, HAL_SIDE_LEFT), 500 * BOARD_CURRENT_UA_PER_LSB / 1000);
    adc[HAL_SIDE_LEFT] = ADC_CODE_MASK - 1u; /* the last code that measures */
    assert_true(hal_current_read_ma(&hal, HAL_SIDE_LEFT) < SAFETY_OVERCURRENT_TRIP_MAX_MA);
    adc[HAL_SIDE_LEFT] = ADC_CODE_MASK; /* saturated */
    adc[HAL_SIDE_RIGHT] = 0;
    /* above the largest trip the parameters allow (current_limit's maximum, x 3/2, capped) */
    const int32_t trip_max = SAFETY_OVERCURRENT_TRIP_MAX_MA;
    (void)PARAM_CURRENT_LIMIT_MAX_RAW;
    assert_true(hal_current_read_ma(&hal, HAL_SIDE_LEFT) > trip_max);
    assert_true(hal_current_read_ma(&hal, HAL_SIDE_RIGHT) < -trip_max);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_hal_current_read_ma_saturated_sense_trips_at_any_limit),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
