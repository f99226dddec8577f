/* hal_sim.c - hal.h for the simulator (see hal_sim.h). */
#include "hal_sim.h"

#include <errno.h>
#include <fcntl.h>
#include <math.h>
#include <stdio.h>
#include <string.h>
#include <unistd.h>

#include "xorshift.h"

void hal_sim_init(hal_t *h, plant_t *p, canlink_t *link)
{
    memset(h, 0, sizeof *h);
    h->plant = p;
    h->link = link;
    h->nvm_fd = -1;
    memset(h->nvm, 0xFF, sizeof h->nvm);
    h->can_rng = 0xD1B54A32D192ED03u;
}

void hal_sim_set_time(hal_t *h, uint64_t t_us)
{
    h->now_us = t_us;
    if (h->can_bus_off && !h->can_off_held && t_us >= h->can_recover_us) {
        h->can_bus_off = false;
        h->can_tec = 0;
    }
}

static void can_go_bus_off(hal_t *h, bool held)
{
    if (!h->can_bus_off)
        h->can_bus_offs++;
    h->can_bus_off = true;
    h->can_off_held = held;
    h->can_recover_us = h->now_us + HAL_SIM_CAN_RECOVERY_US;
}

void hal_sim_can_bus_off(hal_t *h, bool on)
{
    if (on)
        can_go_bus_off(h, true);
    else if (h->can_bus_off && h->can_off_held)
        can_go_bus_off(h, false); /* the recovery counts from now */
}

bool hal_sim_can_rx_ok(const hal_t *h)
{
    return !h->can_bus_off;
}

/* One draw of can-tx-fail. */
static bool can_tx_fails(hal_t *h)
{
    if (h->can_tx_fail_percent <= 0.0)
        return false;
    return xorshift_percent_draw(&h->can_rng, h->can_tx_fail_percent);
}

bool hal_sim_open_nvm(hal_t *h, const char *path, char *err, size_t err_len)
{
    int fd = open(path, O_RDWR | O_CREAT, 0644);
    if (fd < 0) {
        snprintf(err, err_len, "--nvm %s: %s", path, strerror(errno));
        return false;
    }
    memset(h->nvm, 0xFF, sizeof h->nvm);
    ssize_t n = pread(fd, h->nvm, sizeof h->nvm, 0);
    if (n < 0) {
        snprintf(err, err_len, "--nvm %s: %s", path, strerror(errno));
        close(fd);
        return false;
    }
    h->nvm_fd = fd;
    return true;
}

void hal_sim_close(hal_t *h)
{
    if (h->nvm_fd >= 0)
        close(h->nvm_fd);
    h->nvm_fd = -1;
}

double hal_sim_motor_voltage(const hal_t *h, hal_side_t side)
{
    return h->duty_q15[side] / 32767.0 * plant_battery_voltage_v(h->plant);
}

static int64_t encoder_count(const hal_t *h, hal_side_t side)
{
    return plant_encoder_count(h->plant, (int)side) - h->enc_offset[side];
}

void hal_sim_set_encoder_dead(hal_t *h, hal_side_t side, bool dead)
{
    if (dead && !h->encoder_dead[side])
        h->encoder_frozen[side] = (uint16_t)((uint64_t)encoder_count(h, side) & 0xFFFFu);
    if (!dead && h->encoder_dead[side]) {
        /* count on from the frozen register: offset so that count == frozen now */
        int64_t now = encoder_count(h, side);
        h->enc_offset[side] += (int64_t)(uint16_t)((uint64_t)now - h->encoder_frozen[side]);
    }
    h->encoder_dead[side] = dead;
}

/* ---------------------------------------------------------------- hal.h */

uint16_t hal_encoder_read(hal_t *h, hal_side_t side)
{
    if (h->encoder_dead[side])
        return h->encoder_frozen[side];
    /* a 16-bit timer register: the count modulo 2^16 (two's complement wrap) */
    return (uint16_t)((uint64_t)encoder_count(h, side) & 0xFFFFu);
}

void hal_pwm_set(hal_t *h, hal_side_t side, int16_t duty_q15)
{
    if (duty_q15 < -HAL_PWM_DUTY_MAX_Q15) /* -32768 is outside the contract */
        duty_q15 = -HAL_PWM_DUTY_MAX_Q15;
    h->duty_q15[side] = duty_q15;
}

int32_t hal_current_read_ma(hal_t *h, hal_side_t side)
{
    return (int32_t)lround(plant_current_a(h->plant, (int)side) * 1000.0);
}

uint32_t hal_battery_read_mv(hal_t *h)
{
    double v = plant_battery_voltage_v(h->plant);
    return v <= 0.0 ? 0u : (uint32_t)lround(v * 1000.0);
}

bool hal_can_send(hal_t *h, const hal_can_frame_t *frame)
{
    if (h->can_bus_off)
        return false;
    if (can_tx_fails(h)) {
        /* no acknowledgement, say: the frame is lost after its retries */
        h->can_tx_failed++;
        h->can_tec += HAL_SIM_CAN_TEC_FAIL;
        if (h->can_tec > HAL_SIM_CAN_TEC_BUS_OFF)
            can_go_bus_off(h, false);
        return false;
    }
    if (h->can_tec > 0)
        h->can_tec--;
    if (h->tx_tap)
        h->tx_tap(h->tx_tap_ctx, frame);
    return h->link ? canlink_send(h->link, frame) : true; /* canlink counts refusals */
}

hal_can_error_state_t hal_can_error_state(hal_t *h)
{
    if (h->can_bus_off)
        return HAL_CAN_BUS_OFF;
    return h->can_tec > HAL_SIM_CAN_TEC_PASSIVE ? HAL_CAN_ERROR_PASSIVE : HAL_CAN_ERROR_ACTIVE;
}

void hal_can_estop_filter(hal_t *h, uint16_t estop_a, uint16_t estop_b)
{
    h->estop_id[0] = estop_a;
    h->estop_id[1] = estop_b;
    h->estop_set = true;
    h->estop_errno = 0;
    if (h->link && !canlink_set_estop_filter(h->link, estop_a, estop_b))
        h->estop_errno = errno ? errno : EINVAL;
}

bool hal_sim_is_estop(const hal_t *h, uint16_t id)
{
    return h->estop_set && (id == h->estop_id[0] || id == h->estop_id[1]);
}

uint32_t hal_nvm_size(hal_t *h)
{
    (void)h;
    return HAL_SIM_NVM_SIZE;
}

bool hal_nvm_read(hal_t *h, uint32_t addr, void *buf, uint32_t len)
{
    if (addr > HAL_SIM_NVM_SIZE || len > HAL_SIM_NVM_SIZE - addr)
        return false;
    memcpy(buf, h->nvm + addr, len);
    return true;
}

bool hal_nvm_write(hal_t *h, uint32_t addr, const void *buf, uint32_t len)
{
    if (addr > HAL_SIM_NVM_SIZE || len > HAL_SIM_NVM_SIZE - addr)
        return false;
    const uint8_t *b = buf;
    for (uint32_t i = 0; i < len; i++) {
        h->nvm[addr + i] = b[i];
        /* byte by byte, so that a kill at any moment tears the store as power loss would */
        if (h->nvm_fd >= 0 && pwrite(h->nvm_fd, &b[i], 1, (off_t)(addr + i)) != 1)
            return false;
    }
    return true;
}
