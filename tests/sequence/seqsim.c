/*
 * seqsim.c - the sequence tests' world: the real firmware (libfw) on the
 * simulator's HAL (sim/hal_sim.c) and physics plant (sim/plant.c), stepped
 * 1 ms at a time, with no bus and no clock. A small C API for ctypes
 * (tests/sequence/binding.py); the closed loop it copies is sim/closedloop.c's
 * step (faults, frames to the receive interrupts, fw_step, plant_step).
 *
 * It touches the firmware through fw.h's functions and hal.h alone; what the
 * tests need beyond fw_get_status (PWM duty, the true wheel motion, the frames
 * sent) it reads on the HAL and plant side.
 */
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include "fw.h"
#include "hal_sim.h"
#include "plant.h"
#include "robot.h"

#define SEQ_TX_MAX 4096u /* frames sent and not yet taken */

typedef struct seq_world {
    plant_t plant;
    hal_t hal;
    fw_t fw;
    uint64_t t_us;                      /* simulated time of the next step */
    uint32_t epoch_us;                  /* the firmware's counter at t = 0 */
    hal_can_frame_t tx[SEQ_TX_MAX];     /* frames the firmware sent (the HAL's tap) */
    uint32_t tx_count;
    uint32_t tx_lost;                   /* beyond SEQ_TX_MAX, untaken */
} seq_world_t;

/* One step's observation, for binding.py (keep the two in the same order). */
typedef struct {
    uint64_t t_us;            /* simulated time of the step */
    int32_t state, faults, warnings;
    int32_t duty_q15[2];      /* PWM duty the step set (the HAL's view) */
    double angle_rad[2];      /* true wheel angles after the step's 1 ms */
    double speed_rad_s[2];    /* true wheel speeds after it */
    double x_m, y_m, theta_rad, v_m_s, omega_rad_s; /* true body motion after it */
    double battery_v;         /* plant battery */
    int32_t est_speed_mrad_s[2]; /* the firmware's wheel speed estimates */
    int32_t voltage_mv[2];    /* the firmware's commanded voltages */
    int32_t can_state;        /* hal_can_error_state */
    int32_t tx_pending;       /* frames sent and not yet taken */
} seq_obs_t;

static void seq_tap(void *ctx, const hal_can_frame_t *f)
{
    seq_world_t *w = ctx;
    if (w->tx_count < SEQ_TX_MAX)
        w->tx[w->tx_count++] = *f;
    else
        w->tx_lost++;
}

/* robot_ini: an INI file (sim/robot.h), or NULL for the default robot. NULL on a bad file. */
seq_world_t *seq_new(const char *robot_ini, uint32_t epoch_us)
{
    seq_world_t *w = calloc(1, sizeof *w);
    if (!w)
        return NULL;
    robot_t r;
    char err[256];
    robot_defaults(&r);
    if (robot_ini && !robot_load(&r, robot_ini, err, sizeof err)) {
        free(w);
        return NULL;
    }
    plant_init(&w->plant, &r);
    hal_sim_init(&w->hal, &w->plant, NULL);
    w->hal.tx_tap = seq_tap;
    w->hal.tx_tap_ctx = w;
    w->epoch_us = epoch_us;
    fw_init(&w->fw, &w->hal, epoch_us, 0);
    return w;
}

void seq_free(seq_world_t *w)
{
    free(w);
}

/* An exact copy, every pointer into the world moved to the copy's. The world
 * holds no pointer out of itself but the tap (a function): any word that reads
 * as an address inside the original is one of its internal pointers (the
 * firmware's hal, the HAL's plant and tap context, or whatever a refactor of
 * fw_t adds), so the copy needs no knowledge of fw_t's fields. */
seq_world_t *seq_clone(const seq_world_t *w)
{
    seq_world_t *c = malloc(sizeof *c);
    if (!c)
        return NULL;
    memcpy(c, w, sizeof *c);
    const uintptr_t lo = (uintptr_t)w, hi = lo + sizeof *w;
    unsigned char *b = (unsigned char *)c;
    for (size_t off = 0; off + sizeof(uintptr_t) <= offsetof(seq_world_t, tx); off += sizeof(uintptr_t)) {
        uintptr_t v;
        memcpy(&v, b + off, sizeof v);
        if (v >= lo && v < hi) {
            v = v - lo + (uintptr_t)c;
            memcpy(b + off, &v, sizeof v);
        }
    }
    return c;
}

/* A frame arrives on the bus: to the ESTOP FIFO's interrupt or the receive
 * interrupt, as the firmware's filter routes it. Returns 0 when the controller
 * is bus-off (the frame never reaches the firmware), 1 when queued, 2 when it
 * went to the ESTOP FIFO. */
int seq_rx(seq_world_t *w, uint16_t id, uint8_t dlc, const uint8_t *data)
{
    if (!hal_sim_can_rx_ok(&w->hal))
        return 0;
    hal_can_frame_t f = { .id = id, .dlc = dlc };
    memcpy(f.data, data, dlc > 8 ? 8 : dlc);
    if (hal_sim_is_estop(&w->hal, id)) {
        fw_can_estop_isr(&w->fw);
        return 2;
    }
    fw_can_rx_isr(&w->fw, &f);
    return 1;
}

/* One control period (sim/closedloop.c's order): the firmware's step at the
 * simulated time, then the plant 1 ms on duty x battery voltage. */
void seq_step(seq_world_t *w, seq_obs_t *o)
{
    hal_sim_set_time(&w->hal, w->t_us);
    fw_step(&w->fw, (uint32_t)((uint64_t)w->epoch_us + w->t_us));
    plant_step(&w->plant, hal_sim_motor_voltage(&w->hal, HAL_SIDE_LEFT),
               hal_sim_motor_voltage(&w->hal, HAL_SIDE_RIGHT), FW_STEP_PERIOD_US * 1e-6);
    fw_status_t st;
    fw_get_status(&w->fw, &st);
    plant_state_t s;
    plant_get_state(&w->plant, &s);
    memset(o, 0, sizeof *o);
    o->t_us = w->t_us;
    o->state = st.state;
    o->faults = st.faults;
    o->warnings = st.warnings;
    for (int k = 0; k < 2; k++) {
        o->duty_q15[k] = w->hal.duty_q15[k];
        o->angle_rad[k] = s.angle_rad[k];
        o->speed_rad_s[k] = s.speed_rad_s[k];
        o->est_speed_mrad_s[k] = st.wheel_speed_mrad_s[k];
        o->voltage_mv[k] = st.voltage_mv[k];
    }
    o->x_m = s.x_m;
    o->y_m = s.y_m;
    o->theta_rad = s.theta_rad;
    o->v_m_s = s.v_m_s;
    o->omega_rad_s = s.omega_rad_s;
    o->battery_v = plant_battery_voltage_v(&w->plant);
    o->can_state = (int32_t)hal_can_error_state(&w->hal);
    o->tx_pending = (int32_t)w->tx_count;
    w->t_us += FW_STEP_PERIOD_US;
}

/* Take up to max frames the firmware sent, oldest first; returns how many. */
int seq_tx_take(seq_world_t *w, hal_can_frame_t *out, int max)
{
    uint32_t n = w->tx_count < (uint32_t)max ? w->tx_count : (uint32_t)max;
    memcpy(out, w->tx, n * sizeof *out);
    memmove(w->tx, w->tx + n, (w->tx_count - n) * sizeof *out);
    w->tx_count -= n;
    return (int)n;
}

/* Fault injection, as sim/faults.c's kinds (the cause on or gone):
 * 0 encoder-dead, 1 wheel-stall, 2 motor-open (side), 3 battery-sag (arg V;
 * off: the robot file's voltage), 4 can-bus-off (held while on; off starts the
 * recovery), 5 can-tx-fail (arg percent). */
void seq_fault(seq_world_t *w, int kind, int side, int on, double arg)
{
    switch (kind) {
    case 0: hal_sim_set_encoder_dead(&w->hal, (hal_side_t)side, on != 0); break;
    case 1: plant_set_wheel_locked(&w->plant, side, on != 0); break;
    case 2: plant_set_motor_open(&w->plant, side, on != 0); break;
    case 3: plant_set_battery_voltage(&w->plant, on ? arg : w->plant.robot.battery_voltage_v); break;
    case 4: hal_sim_can_bus_off(&w->hal, on != 0); break;
    case 5: w->hal.can_tx_fail_percent = on ? arg : 0.0; break;
    default: break;
    }
}

/* The robot's nominal constants the invariants need. */
double seq_robot_battery_v(const seq_world_t *w) { return w->plant.robot.battery_voltage_v; }
double seq_robot_wheel_radius_m(const seq_world_t *w) { return w->plant.robot.wheel_radius_m; }
double seq_robot_half_track_m(const seq_world_t *w) { return w->plant.b_m; }
/* kinetic energy = m_eff v^2 / 2 + i_eff omega^2 / 2 (docs/model.md §3.2: wheels included) */
double seq_robot_m_eff_kg(const seq_world_t *w) { return w->plant.m_eff_kg; }
double seq_robot_i_eff_kg_m2(const seq_world_t *w) { return w->plant.i_eff_kg_m2; }
uint32_t seq_world_size(void) { return (uint32_t)sizeof(seq_world_t); }
