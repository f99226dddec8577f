/*
 * fw_step_bench.c - docs/targets.md figure 2 harness: the firmware's control step on
 * x86-64 at -O2, telemetry included, for counting instructions with callgrind.
 *
 *   fw_step_bench STEPS [check]
 *
 * Links build/rel/libfw.a with a HAL of its own (below) that stands for the
 * board: every hal.h function reads or writes a field of struct hal, as a
 * register access would, so the count is the firmware's work. The "plant"
 * behind it (a first-order wheel per side, the default robot's 2.88 rad/s per V
 * and 0.18 s, a resistive motor current, a 12 V battery) is advanced by the
 * harness between steps, outside fw_step, so callgrind's --toggle-collect=fw_step
 * does not count it. The encoder registers advance at the simulated wheel speed
 * (1920 counts per wheel revolution), so the speed estimators, odometry and PI
 * loops all see plausible, changing input.
 *
 * Sequence: fw_init (NVM erased: defaults), with "check" a PARAM_REQUEST
 * WRITE e2e_mode = CHECK (docs/protocol.md "End-to-end protection"), SET_STATE ENABLE through
 * fw_can_rx_isr, then one step per 1 ms with a CMD_VELOCITY frame every 20 ms
 * (a slowly varying arc, 0.3..0.5 m/s, +-1 rad/s), default telemetry rates
 * (odometry group every 20 ms, heartbeat group every 100 ms). Prints the final
 * state so the work cannot be optimised away and a wrong run shows.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "e2e.h"
#include "fw.h"
#include "hal.h"

#define NVM_SIZE 1024u

struct hal {
    uint16_t enc[HAL_SIDE_COUNT];   /* encoder counter registers */
    int16_t duty[HAL_SIDE_COUNT];   /* last duty set */
    int32_t current_ma[HAL_SIDE_COUNT];
    uint32_t battery_mv;
    uint32_t tx_frames;             /* frames "sent" */
    uint8_t nvm[NVM_SIZE];          /* erased: 0xFF */
};

uint16_t hal_encoder_read(hal_t *h, hal_side_t side) { return h->enc[side]; }
void hal_pwm_set(hal_t *h, hal_side_t side, int16_t duty_q15) { h->duty[side] = duty_q15; }
int32_t hal_current_read_ma(hal_t *h, hal_side_t side) { return h->current_ma[side]; }
uint32_t hal_battery_read_mv(hal_t *h) { return h->battery_mv; }
bool hal_can_send(hal_t *h, const hal_can_frame_t *frame)
{
    (void)frame;
    h->tx_frames++;
    return true;
}
hal_can_error_state_t hal_can_error_state(hal_t *h)
{
    (void)h;
    return HAL_CAN_ERROR_ACTIVE;
}
void hal_can_estop_filter(hal_t *h, uint16_t estop_a, uint16_t estop_b)
{
    (void)h;
    (void)estop_a;
    (void)estop_b;
}
uint32_t hal_nvm_size(hal_t *h)
{
    (void)h;
    return NVM_SIZE;
}
bool hal_nvm_read(hal_t *h, uint32_t addr, void *buf, uint32_t len)
{
    if (addr > NVM_SIZE || len > NVM_SIZE - addr)
        return false;
    memcpy(buf, h->nvm + addr, len);
    return true;
}
bool hal_nvm_write(hal_t *h, uint32_t addr, const void *buf, uint32_t len)
{
    if (addr > NVM_SIZE || len > NVM_SIZE - addr)
        return false;
    memcpy(h->nvm + addr, buf, len);
    return true;
}

/* the harness's wheel model, advanced between steps */
typedef struct {
    double speed_rad_s[HAL_SIDE_COUNT];
    double counts[HAL_SIDE_COUNT];
} bench_plant_t;

static void bench_plant_step(bench_plant_t *p, hal_t *h, double dt_s)
{
    const double vbat = 12.0, gain = 2.88, tau = 0.18, r_ohm = 2.1818, cpr = 1920.0;
    for (int s = 0; s < HAL_SIDE_COUNT; s++) {
        double v = h->duty[s] / 32767.0 * vbat;
        p->speed_rad_s[s] += (gain * v - p->speed_rad_s[s]) * dt_s / tau;
        p->counts[s] += p->speed_rad_s[s] * cpr / (2.0 * M_PI) * dt_s;
        h->enc[s] = (uint16_t)((uint64_t)(int64_t)floor(p->counts[s]) & 0xFFFFu);
        double amps = (v - p->speed_rad_s[s] / gain) / r_ohm;
        h->current_ma[s] = (int32_t)lround(amps * 1000.0);
    }
    h->battery_mv = 12000u - (uint32_t)(abs(h->current_ma[0]) + abs(h->current_ma[1])) / 20u;
}

static void put_i16(uint8_t *d, int v)
{
    d[0] = (uint8_t)((unsigned)v & 0xFFu);
    d[1] = (uint8_t)(((unsigned)v >> 8) & 0xFFu);
}

/* A protected frame's E2E bytes: the counter before the CRC, the CRC last
 * (computed here, outside the counted functions). */
static void seal(hal_can_frame_t *f, unsigned counter)
{
    f->data[f->dlc - 2u] = (uint8_t)(counter & E2E_COUNTER_MASK);
    f->data[f->dlc - 1u] = e2e_crc(f->id, f->data, f->dlc - 1u);
}

int main(int argc, char **argv)
{
    long steps = argc > 1 ? strtol(argv[1], NULL, 10) : 10000;
    bool check = argc > 2 && strcmp(argv[2], "check") == 0;
    static hal_t hal;
    static fw_t fw;
    bench_plant_t plant = { { 0.0, 0.0 }, { 0.0, 0.0 } };
    memset(hal.nvm, 0xFF, sizeof hal.nvm);
    hal.battery_mv = 12000u;

    fw_init(&fw, &hal, 0u, 0u);
    if (check) {
        /* PARAM_REQUEST WRITE e2e_mode = CHECK, node 1: id 0x028, op, index, value int32 LE */
        hal_can_frame_t pw = { .id = 0x028, .dlc = 8, .data = { 1, PARAM_E2E_MODE, 0, 0, PARAM_E2E_MODE_CHECK, 0, 0, 0 } };
        fw_can_rx_isr(&fw, &pw);
        fw_step(&fw, 0u);
    }
    /* SET_STATE ENABLE, node 1: id 1 << 5 | 0x02, DLC 3 (request, E2E counter, CRC) */
    hal_can_frame_t en = { .id = 0x022, .dlc = 3, .data = { 1 } };
    seal(&en, 0u);
    fw_can_rx_isr(&fw, &en);

    for (long k = 0; k < steps; k++) {
        uint32_t now_us = (uint32_t)((uint64_t)(k + 1) * FW_STEP_PERIOD_US);
        if (k % 20 == 0) {
            /* CMD_VELOCITY, node 1: id 0x024, DLC 6, linear mm/s, angular mrad/s (int16 LE),
             * E2E counter and CRC */
            hal_can_frame_t cv = { .id = 0x024, .dlc = 6, .data = { 0 } };
            double ph = (double)k * 1e-3;
            put_i16(&cv.data[0], (int)lround(400.0 + 100.0 * sin(ph / 3.0)));
            put_i16(&cv.data[2], (int)lround(1000.0 * sin(ph / 2.0)));
            seal(&cv, (unsigned)(k / 20));
            fw_can_rx_isr(&fw, &cv);
        }
        fw_step(&fw, now_us);
        bench_plant_step(&plant, &hal, 1e-3);
    }
    fw_status_t st;
    fw_get_status(&fw, &st);
    printf("steps %ld state %u faults %u warnings %u pose %d %d um %d urad wheels %d %d mrad/s "
           "tx %u\n",
           steps, st.state, st.faults, st.warnings, st.x_um, st.y_um, st.theta_urad,
           st.wheel_speed_mrad_s[0], st.wheel_speed_mrad_s[1], hal.tx_frames);
    return st.state == 2 && st.faults == 0 ? 0 : 1;
}
