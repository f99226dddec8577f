/*
 * fake_hal.c - the unit tests' HAL (see fake_hal.h).
 */
#include "fake_hal.h"

#include <stddef.h>
#include <string.h>

void fake_hal_init(hal_t *hal)
{
    memset(hal, 0, sizeof *hal);
    hal->battery_mv = FAKE_HAL_BATTERY_MV;
    memset(hal->nvm, FAKE_HAL_NVM_ERASED, sizeof hal->nvm);
    hal->nvm_size = FAKE_HAL_NVM_SIZE;
}

void fake_hal_can_clear(hal_t *hal)
{
    hal->can_log_count = 0;
    hal->can_log_lost = 0;
    hal->can_send_calls = 0;
}

const hal_can_frame_t *fake_hal_can_last(const hal_t *hal)
{
    return hal->can_log_count == 0 ? NULL : &hal->can_log[hal->can_log_count - 1];
}

void fake_hal_nvm_fail_after(hal_t *hal, uint32_t n_bytes)
{
    hal->nvm_fail_armed = true;
    hal->nvm_write_budget = n_bytes;
}

void fake_hal_nvm_fail_never(hal_t *hal)
{
    hal->nvm_fail_armed = false;
    hal->nvm_write_budget = 0;
}

uint16_t hal_encoder_read(hal_t *hal, hal_side_t side)
{
    hal->encoder_read_calls++;
    return hal->encoder[side];
}

void hal_pwm_set(hal_t *hal, hal_side_t side, int16_t duty_q15)
{
    hal->pwm_set_calls[side]++;
    hal->pwm_duty_q15[side] = duty_q15;
}

int32_t hal_current_read_ma(hal_t *hal, hal_side_t side)
{
    hal->current_read_calls++;
    return hal->current_ma[side];
}

uint32_t hal_battery_read_mv(hal_t *hal)
{
    hal->battery_read_calls++;
    return hal->battery_mv;
}

bool hal_can_send(hal_t *hal, const hal_can_frame_t *frame)
{
    hal->can_send_calls++;
    if (hal->can_tx_full || hal->can_error_state == HAL_CAN_BUS_OFF) {
        return false;
    }
    if (hal->can_log_count < FAKE_HAL_CAN_LOG_MAX) {
        hal->can_log[hal->can_log_count++] = *frame;
    } else {
        hal->can_log_lost++;
    }
    return true;
}

hal_can_error_state_t hal_can_error_state(hal_t *hal)
{
    return hal->can_error_state;
}

void hal_can_estop_filter(hal_t *hal, uint16_t estop_a, uint16_t estop_b)
{
    hal->estop_filter_calls++;
    hal->estop_id[0] = estop_a;
    hal->estop_id[1] = estop_b;
}

bool fake_hal_can_is_estop(const hal_t *hal, uint16_t id)
{
    return hal->estop_filter_calls > 0 && (id == hal->estop_id[0] || id == hal->estop_id[1]);
}

uint32_t hal_nvm_size(hal_t *hal)
{
    return hal->nvm_size;
}

static bool nvm_in_range(const hal_t *hal, uint32_t addr, uint32_t len)
{
    return addr <= hal->nvm_size && len <= hal->nvm_size - addr;
}

bool hal_nvm_read(hal_t *hal, uint32_t addr, void *buf, uint32_t len)
{
    hal->nvm_read_calls++;
    if (hal->nvm_read_fail || !nvm_in_range(hal, addr, len)) {
        return false;
    }
    memcpy(buf, &hal->nvm[addr], len);
    return true;
}

bool hal_nvm_write(hal_t *hal, uint32_t addr, const void *buf, uint32_t len)
{
    const uint8_t *src = buf;

    hal->nvm_write_calls++;
    if (!nvm_in_range(hal, addr, len)) {
        return false;
    }
    for (uint32_t i = 0; i < len; i++) {
        if (hal->nvm_fail_armed) {
            if (hal->nvm_write_budget == 0) {
                return false; /* torn here: bytes 0 .. i-1 landed */
            }
            hal->nvm_write_budget--;
        }
        hal->nvm[addr + i] = src[i];
        hal->nvm_bytes_written++;
    }
    return true;
}
