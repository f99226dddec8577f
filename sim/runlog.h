/*
 * runlog.h - ddrive-sim's --log: a CSV row of plant and firmware state every
 * odometry period, or, for a path ending in .mcap, an MCAP recording
 * (docs/foxglove.md §3) with the channels `ddrive record FILE.mcap` writes
 * (host/src/ddrive/mcap_log.py) and the plant's state:
 *
 *   /ddrive/can          every frame: rx = reached the firmware's receive path (from
 *                        the bus or --replay), tx = sent by the firmware or the simulator
 *                        (and a SIM_STEP the simulator took)
 *   /ddrive/<MESSAGE>    each frame decoded with the DBC (build/gen/ddrive_json.h, generated
 *                        from the DBC with mcap_log.py's JSON schemas), physical units, node
 *   /tf                  foxglove.FrameTransform: odom->base_link from the node's ODOM_POSE,
 *                        world->truth from the plant at the log rate, world->odom identity
 *                        once a second
 *   /ddrive/log          foxglove.Log: state changes, new faults, warnings on and off,
 *                        goal status changes (of the node's HEARTBEAT and GOAL_STATUS)
 *   /ddrive/sim_state    ddrive.SimState: the CSV's columns, one message per CSV row
 *
 * Every message is JSON (the Foxglove schemas as "jsonschema"), stamped with simulated
 * time in ns: a frame sent in a step at the step's time, a replayed frame at its time
 * in the replay log.
 */
#ifndef DDRIVE_SIM_RUNLOG_H
#define DDRIVE_SIM_RUNLOG_H

#include <stdbool.h>
#include <stdint.h>
#include <stdio.h>

#include "ddrive_json.h"
#include "fw.h"
#include "hal.h"
#include "hal_sim.h"
#include "mcap.h"
#include "plant.h"

#define RUNLOG_COLS 26

/* One column of the CSV and of /ddrive/sim_state. */
typedef struct {
    const char *name;
    const char *fmt;      /* printf format of its double value (integers "%.0f") */
    const char *unit;
    bool integer;
} runlog_col_t;

extern const runlog_col_t runlog_cols[RUNLOG_COLS];

/* One row's values. */
void runlog_values(double v[RUNLOG_COLS], uint64_t t_us, const plant_state_t *s, const hal_t *h,
                   const fw_status_t *fs);

/* The CSV */
void runlog_csv_header(FILE *f);
void runlog_csv_row(FILE *f, const double v[RUNLOG_COLS]);

/* The MCAP */
typedef struct {
    mcap_writer_t w;
    uint8_t node;                              /* the node whose frames drive /tf and /ddrive/log */
    uint16_t raw, tf, log, state;              /* channel ids */
    uint16_t msg[DDRIVE_JSON_MESSAGE_COUNT];   /* channel of each decoded message; UINT16_MAX: none yet */
    uint16_t msg_schema[DDRIVE_JSON_MESSAGE_COUNT];
    bool have_state;
    uint8_t fw_state, faults, warnings;
    uint8_t goal_status[256];                  /* last status + 1 of each goal id; 0: none */
    bool odom_sent;
    uint64_t odom_sent_ns;                     /* the last world->odom */
    char *buf;                                 /* a message's JSON text */
    size_t len, cap;
    uint64_t frames;
} runlog_mcap_t;

void runlog_mcap_open(runlog_mcap_t *m, FILE *f, uint8_t node);
/* A frame: rx (reached the firmware) or tx, at simulated time t_us. */
void runlog_mcap_frame(runlog_mcap_t *m, uint64_t t_us, const hal_can_frame_t *fr, bool rx);
/* A row (of simulated time t_us): /ddrive/sim_state and world->truth (and world->odom
 * once a second). */
void runlog_mcap_row(runlog_mcap_t *m, uint64_t t_us, const double v[RUNLOG_COLS]);
/* The summary and footer; false if a write failed. Does not close the file. */
bool runlog_mcap_close(runlog_mcap_t *m);

#endif /* DDRIVE_SIM_RUNLOG_H */
