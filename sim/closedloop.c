/*
 * closedloop.c - ddrive-sim's closed loop: plant + firmware + SocketCAN link.
 *
 * One control period (1 ms of simulated time) is, in this order:
 *   1. faults due now take effect;
 *   2. received frames reach the firmware's receive "interrupts" in bus order,
 *      each to the one its id is routed to (fw_can_estop_isr for the ESTOP ids,
 *      fw_can_rx_isr for the others): from the bus, at most RX_PER_STEP_MAX
 *      ordinary frames, and on up to every ESTOP the ESTOP socket (the
 *      controller's ESTOP FIFO) holds (sim/rxorder.h); or from the --replay log
 *      at their timestamps;
 *   3. one firmware step at the simulated time; it reads the sensors (the
 *      plant's state now), sets the PWM duty and sends the telemetry that is due;
 *   4. SIM_TRUTH (with --truth) and the --log row, every odometry period;
 *   5. the plant advances 1 ms with motor voltage = duty x battery voltage.
 * With --lockstep, steps run only as granted by SIM_STEP (sim/lockstep.h): step 2
 * takes its frames from what arrived before the grant, and a SIM_CLOCK follows
 * step 4 of a grant's last step.
 * Pacing (--speed) only decides when a period starts on the wall clock; the
 * firmware sees simulated time alone, so a late wake-up changes when frames reach
 * the bus, never what the firmware computes.
 *
 * The firmware's time base is a free-running 32-bit microsecond counter that
 * reads --epoch-us (default 0) at simulated time 0, so a run can cross its 2^32
 * wrap early; the plant, --log and --tx-log count simulated time from 0.
 *
 * --tx-log: the HAL's transmit tap writes every frame the firmware sends, in
 * order, stamped with the simulated time of the step; frames the simulator
 * sends itself (SIM_TRUTH) are logged where they are sent.
 *
 * --log FILE.mcap (sim/runlog.h): the same tap and places write the sent frames
 * (tx), the frames offered to the firmware are written where they are taken
 * (rx: a --replay frame at its log time), and the --log row goes to
 * /ddrive/sim_state in place of the CSV.
 */
#include "closedloop.h"

#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

#include "canlink.h"
#include "faults.h"
#include "fw.h"
#include "hal_sim.h"
#include "lockstep.h"
#include "pil.h"
#include "plant.h"
#include "proto.h"
#include "replay.h"
#include "runlog.h"
#include "rxorder.h"
#include "factory.h"

#define STEP_US FW_STEP_PERIOD_US
#define STEP_S (STEP_US * 1e-6)

/* Frames taken from the bus per step at most: twice the firmware's receive queue
 * (so a flood still overflows it and raises RX_OVERRUN) and six times what a
 * 500 kbit/s bus carries in 1 ms (a classic frame is at least 47 bits + 3 of
 * interframe space: 10 frames). A vcan flood has no bit rate: without a bound
 * one step could read for ever and the loop fall behind the wall clock; the
 * excess waits in the socket's buffer, which drops it when full, as a
 * controller's FIFO would. */
#define RX_PER_STEP_MAX (2u * CANQ_CAPACITY)


static uint64_t wall_ns(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (uint64_t)ts.tv_sec * 1000000000u + (uint64_t)ts.tv_nsec;
}

static void sleep_until_ns(uint64_t t_ns)
{
    struct timespec ts = { .tv_sec = (time_t)(t_ns / 1000000000u), .tv_nsec = (long)(t_ns % 1000000000u) };
    while (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &ts, NULL) == EINTR) {
        /* a signal: the loop checks the stop flag right after */
        break;
    }
}

static int32_t round_i32(double x)
{
    if (x > 2147483647.0)
        return INT32_MAX;
    if (x < -2147483648.0)
        return INT32_MIN;
    return (int32_t)lround(x);
}

static double wrap_pi(double a)
{
    a = fmod(a, 2.0 * M_PI);
    if (a > M_PI)
        a -= 2.0 * M_PI;
    if (a <= -M_PI)
        a += 2.0 * M_PI;
    return a;
}

/* One --tx-log line, candump -L format: "(SECONDS.MICROS) IFACE ID#DATA". */
static void tx_log_frame(FILE *f, const char *ifname, uint64_t t_us, const hal_can_frame_t *fr)
{
    fprintf(f, "(%llu.%06llu) %s %03X#", (unsigned long long)(t_us / 1000000u),
            (unsigned long long)(t_us % 1000000u), ifname, (unsigned)(fr->id & 0x7FFu));
    for (unsigned i = 0; i < fr->dlc && i < 8u; i++)
        fprintf(f, "%02X", fr->data[i]);
    fputc('\n', f);
}

/* --tx-log and an MCAP --log: where and when (the simulated time of the current step). */
typedef struct {
    FILE *f;              /* the --tx-log, or NULL */
    runlog_mcap_t *mcap;  /* the MCAP --log, or NULL */
    const char *ifname;   /* --channel, written on each line */
    uint64_t t_us;        /* the step being run */
} tx_log_t;

/* hal_sim's transmit tap. */
static void tx_log_tap(void *ctx, const hal_can_frame_t *fr)
{
    tx_log_t *tl = ctx;
    if (tl->f)
        tx_log_frame(tl->f, tl->ifname, tl->t_us, fr);
    if (tl->mcap)
        runlog_mcap_frame(tl->mcap, tl->t_us, fr, false);
}

static void send_truth(canlink_t *link, tx_log_t *tl, uint8_t node, const plant_state_t *s)
{
    proto_pose_t truth = {
        .x_100um = round_i32(s->x_m * 1e4),
        .y_100um = round_i32(s->y_m * 1e4),
        .theta_100urad = round_i32(wrap_pi(s->theta_rad) * 1e4),
    };
    hal_can_frame_t f;
    proto_encode_sim_truth(node, &truth, &f);
    if (tl->f || tl->mcap)
        tx_log_tap(tl, &f);
    if (link)
        (void)canlink_send(link, &f);
}

/* A frame of the ESTOP FIFO reaches the firmware's ESTOP interrupt; --estop-log
 * records it with the step that obeys it. */
static void rx_estop(fwrun_t *fw, FILE *log, const char *ifname, uint64_t t_us, const hal_can_frame_t *f)
{
    fwrun_estop(fw);
    if (log) {
        tx_log_frame(log, ifname, t_us, f);
        fflush(log); /* rare, and readable while the run goes on */
    }
}

/* What a received frame meets on its way to the firmware (rxorder_io_t's ctx). */
typedef struct {
    fwrun_t *fw;
    hal_t *hal;
    faults_t *faults;
    lockstep_t *ls;       /* a SIM_STEP without --lockstep is taken (ignored) here */
    uint8_t node_id;
    FILE *estop_log;      /* --estop-log, or NULL */
    const char *ifname;
    uint64_t t_us;        /* the step being run */
    canlink_t *link;
    runlog_mcap_t *mcap;  /* the MCAP --log, or NULL */
} rx_ctx_t;

static void rx_deliver(void *ctx, const hal_can_frame_t *f, bool estop)
{
    rx_ctx_t *c = ctx;
    if (!estop && !c->ls->enabled && lockstep_take(c->ls, f, c->node_id)) {
        if (c->mcap) /* the simulator took it: not the firmware's */
            runlog_mcap_frame(c->mcap, c->t_us, f, false);
        return;
    }
    if (c->mcap) /* offered to the firmware (a --fault may still lose it) */
        runlog_mcap_frame(c->mcap, c->t_us, f, true);
    if (faults_drop_rx(c->faults) || !hal_sim_can_rx_ok(c->hal))
        return;
    if (estop)
        rx_estop(c->fw, c->estop_log, c->ifname, c->t_us, f);
    else
        fwrun_rx(c->fw, f);
}

static bool rx_is_estop(void *ctx, uint16_t id)
{
    return hal_sim_is_estop(((rx_ctx_t *)ctx)->hal, id);
}

static int rx_link(void *ctx, hal_can_frame_t *f)
{
    return canlink_recv(((rx_ctx_t *)ctx)->link, f);
}

static int rx_link_estop(void *ctx, hal_can_frame_t *f)
{
    return canlink_recv_estop(((rx_ctx_t *)ctx)->link, f);
}

static int rx_pending(void *ctx, hal_can_frame_t *f)
{
    return lockstep_pop(((rx_ctx_t *)ctx)->ls, f) ? 1 : 0;
}

/* *f = path opened for writing (left NULL when path is NULL). Returns false,
 * with "ddrive-sim: OPTION PATH: why" on stderr, when it cannot be opened. */
static bool open_log(const char *path, const char *option, FILE **f)
{
    if (!path)
        return true;
    *f = fopen(path, "w");
    if (!*f) {
        fprintf(stderr, "ddrive-sim: %s %s: %s\n", option, path, strerror(errno));
        return false;
    }
    return true;
}

int closedloop_run(const sim_opts_t *o, const robot_t *r, const params_t *factory,
                   volatile sig_atomic_t *stop)
{
    char err[256];
    int rc = 0;
    plant_t plant;
    hal_t hal = { .nvm_fd = -1 }; /* hal_sim_close() is safe before hal_sim_init() */
    fwrun_t fw = { .pil = NULL }; /* the firmware: built in, or the --pil image in QEMU */
    faults_t faults;
    canlink_t link = { .fd = -1, .estop_fd = -1 };
    replay_t replay = { 0 };
    FILE *log = NULL;
    runlog_mcap_t mlog;
    const bool log_mcap = o->log_path && mcap_is_path(o->log_path);
    tx_log_t tl = { .f = NULL, .mcap = NULL, .ifname = o->channel, .t_us = 0 };
    FILE *estop_log = NULL;
    bool have_link = false;
    lockstep_t ls;

    lockstep_init(&ls, o->lockstep);

    faults_init(&faults);
    for (int i = 0; i < o->fault_count; i++) {
        if (!faults_add(&faults, o->faults[i], err, sizeof err)) {
            fprintf(stderr, "ddrive-sim: %s\n", err);
            return 2;
        }
    }
    if (o->replay_path && !replay_load(&replay, o->replay_path, err, sizeof err)) {
        fprintf(stderr, "ddrive-sim: --replay %s\n", err);
        return 2;
    }
    /* A replay is a bus of its own: the live bus is used only when asked for. */
    if (!o->replay_path || o->channel_given || o->socketcand) {
        uint16_t port = 0;
        bool ok = o->socketcand ? canlink_open_socketcand(&link, o->channel, o->socketcand_addr,
                                                          o->socketcand_port, o->socketcand_join,
                                                          o->socketcand_remote, &port, err, sizeof err)
                                : canlink_open(&link, o->channel, err, sizeof err);
        if (!ok) {
            fprintf(stderr, "ddrive-sim: %s\n", err);
            rc = 1;
            goto out;
        }
        have_link = true;
        if (o->socketcand && !o->socketcand_join) { /* for scripts: where to connect */
            printf("socketcand %s:%u\n", o->socketcand_addr, (unsigned)port);
            fflush(stdout);
        }
    }
    if (!open_log(o->log_path, "--log", &log) || !open_log(o->tx_log_path, "--tx-log", &tl.f) ||
        !open_log(o->estop_log_path, "--estop-log", &estop_log)) {
        rc = 2;
        goto out;
    }
    if (log && log_mcap) {
        runlog_mcap_open(&mlog, log, 0); /* the node: once the firmware has it */
        tl.mcap = &mlog;
    } else if (log) {
        runlog_csv_header(log);
    }

    plant_init(&plant, r);
    hal_sim_init(&hal, &plant, have_link ? &link : NULL);
    if (tl.f || tl.mcap) {
        hal.tx_tap = tx_log_tap;
        hal.tx_tap_ctx = &tl;
    }
    if (o->nvm_path && !hal_sim_open_nvm(&hal, o->nvm_path, err, sizeof err)) {
        fprintf(stderr, "ddrive-sim: %s\n", err);
        rc = 2;
        goto out;
    }
    if (factory && !factory_seed_store(&hal, factory, o->robot_path, o->nvm_path ? o->nvm_path : "(in memory)",
                               stderr, err, sizeof err)) {
        fprintf(stderr, "ddrive-sim: %s\n", err);
        rc = 1;
        goto out;
    }
    rc = fwrun_init(&fw, &hal, o, o->epoch_us, o->node_given ? (uint8_t)o->node : 0);
    if (rc != 0)
        goto out;
    if (hal.estop_errno) {
        fprintf(stderr, "ddrive-sim: %s: ESTOP socket filter: %s\n", link.ifname, strerror(hal.estop_errno));
        rc = 1;
        goto out;
    }

    fw_status_t fs0;
    fwrun_status(&fw, &fs0);
    const uint8_t node_id = fs0.node_id; /* fixed for the run: the parameter acts at restart */
    if (tl.mcap)
        tl.mcap->node = node_id;

    if (o->lockstep && canlink_is_socketcan(&link) &&
        !lockstep_open(&ls, o->channel, node_id, err, sizeof err)) {
        fprintf(stderr, "ddrive-sim: %s\n", err);
        rc = 1;
        goto out;
    }
    if (o->lockstep) {
        canlink_hold(&link, true); /* nobody reads the bus while a grant runs */
        /* the socket is bound: a host that waits for this line loses no grant */
        printf("ddrive-sim: lockstep on %s, node %u: waiting for SIM_STEP\n", link.ifname,
               (unsigned)node_id);
        fflush(stdout);
    }
    uint64_t end_us = UINT64_MAX;
    if (o->duration_s > 0.0)
        end_us = (uint64_t)llround(o->duration_s * 1e6);
    else if (o->replay_path) /* the tail: long enough for the robot to come to rest */
        end_us = (replay.count ? replay.frames[replay.count - 1].t_us : 0u) + SIM_REPLAY_TAIL_US;
    rxorder_t rxo;
    rxorder_init(&rxo);
    rx_ctx_t rx = { .fw = &fw, .hal = &hal, .faults = &faults, .ls = &ls, .node_id = node_id,
                    .estop_log = estop_log, .ifname = o->channel, .t_us = 0, .link = &link,
                    .mcap = tl.mcap };
    const uint64_t wall0 = wall_ns();
    uint64_t next_report_us = 0;
    for (uint64_t t_us = 0; t_us < end_us && !*stop; t_us += STEP_US) {
        hal_sim_set_time(&hal, t_us);
        canlink_set_time(&link, t_us); /* socketcand stamps frames with simulated time */
        faults_apply(&faults, t_us, &plant, &hal);

        hal_can_frame_t f;
        rx.t_us = t_us;
        if (o->lockstep) {
            const bool grant_start = ls.remaining == 0;
            int k = grant_start ? lockstep_wait_grant(&ls, &link, node_id, t_us, stop) : 1;
            if (k < 0) {
                fprintf(stderr, "ddrive-sim: %s: receive: %s\n", link.ifname, strerror(errno));
                rc = 1;
            }
            if (k <= 0)
                break;
            /* the ESTOP socket, like every frame between grants, at the grant's first
             * step: the host sends only between grants (docs/lockstep.md, "The grant
             * protocol"); the pending queue holds the ESTOPs in their places */
            const rxorder_io_t io = { .recv = rx_pending, .recv_estop = grant_start ? rx_link_estop : NULL,
                                      .is_estop = rx_is_estop, .deliver = rx_deliver, .ctx = &rx,
                                      .empty_is_drained = false };
            k = rxorder_step(&rxo, &io, CANQ_CAPACITY);
            if (k < 0) {
                fprintf(stderr, "ddrive-sim: %s: receive: %s\n", link.ifname, strerror(errno));
                rc = 1;
                break;
            }
        } else if (have_link && !o->replay_path) {
            const rxorder_io_t io = { .recv = rx_link, .recv_estop = rx_link_estop,
                                      .is_estop = rx_is_estop, .deliver = rx_deliver, .ctx = &rx,
                                      .empty_is_drained = true };
            if (rxorder_step(&rxo, &io, RX_PER_STEP_MAX) < 0) {
                fprintf(stderr, "ddrive-sim: %s: receive: %s\n", link.ifname, strerror(errno));
                rc = 1;
                break;
            }
        }
        const hal_can_frame_t *rf;
        while (o->replay_path && (rf = replay_next_due(&replay, t_us)) != NULL) {
            if (tl.mcap) /* at its time in the replay log (this step's or earlier) */
                runlog_mcap_frame(tl.mcap, replay.frames[replay.next - 1].t_us, rf, true);
            if (faults_drop_rx(&faults) || !hal_sim_can_rx_ok(&hal))
                continue;
            if (hal_sim_is_estop(&hal, rf->id))
                rx_estop(&fw, estop_log, o->channel, t_us, rf);
            else
                fwrun_rx(&fw, rf);
        }

        /* the firmware's counter: epoch + simulated time, modulo 2^32 */
        tl.t_us = t_us;
        if (!fwrun_step(&fw, (uint32_t)((uint64_t)o->epoch_us + t_us))) {
            rc = 1;
            break;
        }

        if (t_us >= next_report_us) {
            fw_status_t fs;
            fwrun_status(&fw, &fs);
            uint64_t period_us = (uint64_t)fs.odom_period_ms * 1000u;
            plant_state_t s;
            plant_get_state(&plant, &s);
            if (o->truth && (have_link || tl.f || tl.mcap))
                send_truth(have_link ? &link : NULL, &tl, fs.node_id, &s);
            if (log) {
                double row[RUNLOG_COLS];
                runlog_values(row, t_us, &s, &hal, &fs);
                if (tl.mcap)
                    runlog_mcap_row(tl.mcap, t_us, row);
                else
                    runlog_csv_row(log, row);
            }
            next_report_us = t_us + (period_us ? period_us : STEP_US);
        }

        if (o->lockstep && lockstep_step_done(&ls)) {
            /* the grant is run out: SIM_CLOCK says the time of the next step */
            lockstep_encode_clock(node_id, t_us + STEP_US, &f);
            if (tl.f || tl.mcap)
                tx_log_tap(&tl, &f);
            (void)canlink_send(&link, &f);
            canlink_flush(&link); /* the grant's frames, SIM_CLOCK last, in one go */
        }

        plant_step(&plant, hal_sim_motor_voltage(&hal, HAL_SIDE_LEFT),
                   hal_sim_motor_voltage(&hal, HAL_SIDE_RIGHT), STEP_S);

        if (have_link && !o->lockstep)
            canlink_flush(&link); /* socketcand: the step's frames leave now (SocketCAN: none held) */

        if (o->speed > 0.0 && !o->lockstep) {
            /* absolute deadlines: a late wake-up is caught up, not accumulated */
            uint64_t due = wall0 + (uint64_t)llround((double)(t_us + STEP_US) * 1000.0 / o->speed);
            if (wall_ns() < due)
                sleep_until_ns(due);
        }
    }

out:
    if (tl.mcap && !runlog_mcap_close(tl.mcap) && rc == 0) {
        fprintf(stderr, "ddrive-sim: --log %s: %s\n", o->log_path, strerror(errno));
        rc = 1;
    }
    if (log && fclose(log) != 0 && rc == 0) {
        fprintf(stderr, "ddrive-sim: --log %s: %s\n", o->log_path, strerror(errno));
        rc = 1;
    }
    if (estop_log && fclose(estop_log) != 0 && rc == 0) {
        fprintf(stderr, "ddrive-sim: --estop-log %s: %s\n", o->estop_log_path, strerror(errno));
        rc = 1;
    }
    if (tl.f && fclose(tl.f) != 0 && rc == 0) {
        fprintf(stderr, "ddrive-sim: --tx-log %s: %s\n", o->tx_log_path, strerror(errno));
        rc = 1;
    }
    fwrun_close(&fw);
    hal_sim_close(&hal);
    if (have_link) {
        if (link.tx_dropped)
            fprintf(stderr, "ddrive-sim: %s: %u frames not sent (socket queue full); %u received\n",
                    link.ifname, (unsigned)link.tx_dropped, (unsigned)link.rx_frames);
        canlink_close(&link);
    }
    lockstep_report(&ls, o->channel);
    lockstep_free(&ls);
    replay_free(&replay);
    return rc;
}
