/* faults.c - --fault parsing and injection (see faults.h). */
#include "faults.h"

#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "xorshift.h"

const char faults_help[] =
    "  --fault KIND@T[+DURATION][:ARG]\n"
    "                     inject a fault at simulated time T s (repeatable, up to 16);\n"
    "                     with +DURATION it is undone at T+DURATION s (the cause goes away)\n"
    "      encoder-dead-left|right   the encoder counter register freezes\n"
    "                                (firmware: ENCODER_LEFT|RIGHT once driven)\n"
    "      wheel-stall-left|right    the wheel locks (firmware: ENCODER_LEFT|RIGHT)\n"
    "      motor-open-left|right     the motor circuit opens, no current, no torque\n"
    "                                (firmware: ENCODER_LEFT|RIGHT once driven)\n"
    "      battery-sag:VOLTS         the battery drops to VOLTS (0..60); the end restores\n"
    "                                the robot file's voltage_v (firmware: UNDERVOLTAGE\n"
    "                                below 9.0 V, clearable from 9.5 V)\n"
    "      can-rx-drop:PERCENT       PERCENT (0..100) of received frames never reach the\n"
    "                                firmware (a repeatable pseudo-random choice)\n"
    "      can-bus-off               the CAN controller goes bus-off; recovers 2.8 ms\n"
    "                                (128 x 11 bits at 500 kbit/s) after the cause ends\n"
    "                                (at once without +DURATION) (firmware: CAN_ERROR,\n"
    "                                ACTIVE -> IDLE)\n"
    "      can-tx-fail:PERCENT       PERCENT (0..100) of transmissions fail (error\n"
    "                                counter +8 each: error-passive, bus-off)\n"
    "      e.g. --fault wheel-stall-left@1.0+2.0   --fault battery-sag@3:8.5\n";

void faults_init(faults_t *f)
{
    memset(f, 0, sizeof *f);
    f->rng = 0x9E3779B97F4A7C15u;
}

static const struct {
    const char *name;
    fault_kind_t kind;
    int side;      /* -1: no side */
    bool has_arg;
} kinds[] = {
    { "encoder-dead-left", FAULT_ENCODER_DEAD, HAL_SIDE_LEFT, false },
    { "encoder-dead-right", FAULT_ENCODER_DEAD, HAL_SIDE_RIGHT, false },
    { "wheel-stall-left", FAULT_WHEEL_STALL, HAL_SIDE_LEFT, false },
    { "wheel-stall-right", FAULT_WHEEL_STALL, HAL_SIDE_RIGHT, false },
    { "motor-open-left", FAULT_MOTOR_OPEN, HAL_SIDE_LEFT, false },
    { "motor-open-right", FAULT_MOTOR_OPEN, HAL_SIDE_RIGHT, false },
    { "battery-sag", FAULT_BATTERY_SAG, -1, true },
    { "can-rx-drop", FAULT_CAN_RX_DROP, -1, true },
    { "can-bus-off", FAULT_CAN_BUS_OFF, -1, false },
    { "can-tx-fail", FAULT_CAN_TX_FAIL, -1, true },
};

bool faults_add(faults_t *f, const char *spec, char *err, size_t err_len)
{
    if (f->count == FAULTS_MAX) {
        snprintf(err, err_len, "--fault %s: at most %d faults", spec, FAULTS_MAX);
        return false;
    }
    const char *at = strchr(spec, '@');
    if (!at) {
        snprintf(err, err_len, "--fault %s: expected KIND@T[+DURATION][:ARG]", spec);
        return false;
    }
    size_t klen = (size_t)(at - spec);
    size_t k;
    for (k = 0; k < sizeof kinds / sizeof kinds[0]; k++)
        if (strlen(kinds[k].name) == klen && strncmp(kinds[k].name, spec, klen) == 0)
            break;
    if (k == sizeof kinds / sizeof kinds[0]) {
        snprintf(err, err_len, "--fault %s: unknown kind '%.*s' (see --help)", spec, (int)klen, spec);
        return false;
    }
    errno = 0;
    char *end;
    double t = strtod(at + 1, &end);
    if (end == at + 1 || errno || !isfinite(t) || t < 0.0 || t > 1e9) {
        snprintf(err, err_len, "--fault %s: T must be a time in seconds >= 0", spec);
        return false;
    }
    double dur = -1.0; /* no end */
    if (*end == '+') {
        const char *d = end + 1;
        errno = 0;
        dur = strtod(d, &end);
        if (end == d || errno || !isfinite(dur) || !(dur > 0.0) || dur > 1e9) {
            snprintf(err, err_len, "--fault %s: DURATION must be a time in seconds > 0", spec);
            return false;
        }
    }
    double arg = 0.0;
    if (kinds[k].has_arg) {
        if (*end != ':') {
            snprintf(err, err_len, "--fault %s: %s needs :%s", spec, kinds[k].name,
                     kinds[k].kind == FAULT_BATTERY_SAG ? "VOLTS" : "PERCENT");
            return false;
        }
        const char *a = end + 1;
        errno = 0;
        arg = strtod(a, &end);
        bool bad = end == a || errno || !isfinite(arg) || *end != '\0';
        if (kinds[k].kind == FAULT_BATTERY_SAG && (bad || arg < 0.0 || arg > 60.0)) {
            snprintf(err, err_len, "--fault %s: VOLTS must be 0..60", spec);
            return false;
        }
        if ((kinds[k].kind == FAULT_CAN_RX_DROP || kinds[k].kind == FAULT_CAN_TX_FAIL) &&
            (bad || arg < 0.0 || arg > 100.0)) {
            snprintf(err, err_len, "--fault %s: PERCENT must be 0..100", spec);
            return false;
        }
    } else if (*end != '\0') {
        snprintf(err, err_len, "--fault %s: %s takes no argument", spec, kinds[k].name);
        return false;
    }
    fault_t *x = &f->list[f->count++];
    x->kind = kinds[k].kind;
    x->side = kinds[k].side < 0 ? HAL_SIDE_LEFT : (hal_side_t)kinds[k].side;
    x->at_us = (uint64_t)llround(t * 1e6);
    x->end_us = dur > 0.0 ? x->at_us + (uint64_t)llround(dur * 1e6) : UINT64_MAX;
    x->arg = arg;
    x->applied = false;
    x->ended = false;
    return true;
}

/* Puts fault x on (its start) or off (its end). */
static void fault_set(faults_t *f, const fault_t *x, bool on, plant_t *p, hal_t *h)
{
    switch (x->kind) {
    case FAULT_ENCODER_DEAD: hal_sim_set_encoder_dead(h, x->side, on); break;
    case FAULT_WHEEL_STALL: plant_set_wheel_locked(p, (int)x->side, on); break;
    case FAULT_MOTOR_OPEN: plant_set_motor_open(p, (int)x->side, on); break;
    case FAULT_BATTERY_SAG: plant_set_battery_voltage(p, on ? x->arg : p->robot.battery_voltage_v); break;
    case FAULT_CAN_RX_DROP: f->rx_drop_percent = on ? x->arg : 0.0; break;
    case FAULT_CAN_BUS_OFF:
        hal_sim_can_bus_off(h, on);
        if (on && x->end_us == UINT64_MAX)
            hal_sim_can_bus_off(h, false); /* a one-off burst: recovery from now */
        break;
    case FAULT_CAN_TX_FAIL: h->can_tx_fail_percent = on ? x->arg : 0.0; break;
    }
}

/* Undo the applied faults whose end is due at or before t_us (each once). */
static void faults_end_due(faults_t *f, uint64_t t_us, plant_t *p, hal_t *h)
{
    for (size_t i = 0; i < f->count; i++) {
        fault_t *x = &f->list[i];
        if (!x->applied || x->ended || x->end_us > t_us)
            continue;
        x->ended = true;
        fault_set(f, x, false, p, h);
    }
}

void faults_apply(faults_t *f, uint64_t t_us, plant_t *p, hal_t *h)
{
    /* ends first, so that a fault starting when another of its kind ends wins */
    faults_end_due(f, t_us, p, h);
    for (size_t i = 0; i < f->count; i++) {
        fault_t *x = &f->list[i];
        if (x->applied || x->at_us > t_us)
            continue;
        x->applied = true;
        fault_set(f, x, true, p, h);
    }
    /* a fault whose start and end both fell due since the last call: undone now */
    faults_end_due(f, t_us, p, h);
}

bool faults_drop_rx(faults_t *f)
{
    if (f->rx_drop_percent <= 0.0)
        return false;
    return xorshift_percent_draw(&f->rng, f->rx_drop_percent);
}
