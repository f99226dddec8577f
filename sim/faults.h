/*
 * faults.h - fault injection for ddrive-sim: --fault KIND@T[+DURATION][:ARG],
 * applied at simulated time T (seconds), on the plant, the sensors or the bus,
 * and, with +DURATION, undone at T + DURATION (the cause goes away):
 *
 *   encoder-dead-left|right   the encoder's counter register freezes
 *                             (end: it reads the plant's count again)
 *   wheel-stall-left|right    the wheel is locked (phi' = 0)  (end: released)
 *   motor-open-left|right     the motor's circuit opens: no current flows
 *                             (end: reconnected)
 *   battery-sag:VOLTS         the battery voltage drops to VOLTS
 *                             (end: back to the robot file's voltage_v)
 *   can-rx-drop:PERCENT       that share of received frames never reaches the
 *                             firmware (end: no more drops)
 *   can-bus-off               the CAN controller goes bus-off (sends and
 *                             receives nothing); without +DURATION a one-off
 *                             error burst, with it a bus broken for DURATION;
 *                             the recovery (hal_sim.h) starts when it ends
 *   can-tx-fail:PERCENT       that share of transmissions fails (TEC +8 each:
 *                             error-passive, then bus-off) (end: none fails)
 *
 * An end restores the nominal condition of that kind, whatever other faults of
 * the same kind did in between (faults of one kind are not stacked).
 */
#ifndef DDRIVE_SIM_FAULTS_H
#define DDRIVE_SIM_FAULTS_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "hal_sim.h"
#include "plant.h"

#define FAULTS_MAX 16

typedef enum {
    FAULT_ENCODER_DEAD,
    FAULT_WHEEL_STALL,
    FAULT_MOTOR_OPEN,
    FAULT_BATTERY_SAG,
    FAULT_CAN_RX_DROP,
    FAULT_CAN_BUS_OFF,
    FAULT_CAN_TX_FAIL
} fault_kind_t;

typedef struct {
    fault_kind_t kind;
    hal_side_t side;     /* for the per-side kinds */
    uint64_t at_us;      /* simulated time it takes effect */
    uint64_t end_us;     /* simulated time it is undone; UINT64_MAX = never */
    double arg;          /* volts or percent */
    bool applied;        /* at_us has been reached */
    bool ended;          /* end_us has been reached */
} fault_t;

typedef struct {
    fault_t list[FAULTS_MAX];
    size_t count;
    double rx_drop_percent; /* in force now */
    uint64_t rng;           /* xorshift64 state: drops are repeatable */
} faults_t;

void faults_init(faults_t *f);

/* Parse one --fault argument, KIND@T[+DURATION][:ARG] (T >= 0 s, DURATION > 0 s,
 * both at most 1e9 s), and add it. Returns false with a message naming the
 * argument in err. */
__attribute__((warn_unused_result))
bool faults_add(faults_t *f, const char *spec, char *err, size_t err_len);

/* At simulated time t_us: undo the applied faults whose end is due at or before
 * t_us, then apply the faults due at or before t_us, then undo those of them
 * whose end is due too (each start and each end happens once, an end never
 * before its start). Ends first: a fault of a kind starting when another of the
 * same kind ends is in force afterwards. A battery-sag's end restores
 * p->robot.battery_voltage_v. */
void faults_apply(faults_t *f, uint64_t t_us, plant_t *p, hal_t *h);

/* Should this received frame be dropped (can-rx-drop)? Deterministic sequence. */
bool faults_drop_rx(faults_t *f);

/* The --help text of the fault kinds. */
extern const char faults_help[];

#endif /* DDRIVE_SIM_FAULTS_H */
