/* lockstep.c - the grant protocol of ddrive-sim --lockstep (see lockstep.h). */
#define _GNU_SOURCE /* ppoll */
#include "lockstep.h"

#include <errno.h>
#include <linux/can.h>
#include <linux/can/raw.h>
#include <net/if.h>
#include <poll.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/socket.h>
#include <time.h>
#include <unistd.h>

#include "ddrive_can.h"
#include "proto.h"

#define MSG_OF(frame_id) ((uint32_t)(frame_id) & PROTO_MSG_MASK)
#define PENDING_CAP_MIN 64u

void lockstep_init(lockstep_t *ls, bool enabled)
{
    memset(ls, 0, sizeof *ls);
    ls->enabled = enabled;
    ls->wake_fd = -1;
}

bool lockstep_open(lockstep_t *ls, const char *ifname, uint8_t node_id, char *err, size_t err_len)
{
    int fd = socket(PF_CAN, SOCK_RAW, CAN_RAW);
    if (fd < 0) {
        snprintf(err, err_len, "%s: lockstep socket: %s", ifname, strerror(errno));
        return false;
    }
    const canid_t step = MSG_OF(DDRIVE_CAN_SIM_STEP_FRAME_ID);
    struct can_filter filt[2] = {
        { .can_id = ((canid_t)node_id << PROTO_MSG_BITS) | step, .can_mask = CAN_SFF_MASK | CAN_EFF_FLAG },
        { .can_id = step, .can_mask = CAN_SFF_MASK | CAN_EFF_FLAG }, /* node 0: every simulator */
    };
    struct sockaddr_can addr;
    memset(&addr, 0, sizeof addr);
    addr.can_family = AF_CAN;
    addr.can_ifindex = (int)if_nametoindex(ifname);
    if (setsockopt(fd, SOL_CAN_RAW, CAN_RAW_FILTER, filt, sizeof filt) < 0 ||
        bind(fd, (struct sockaddr *)&addr, sizeof addr) < 0) {
        snprintf(err, err_len, "%s: lockstep socket: %s", ifname, strerror(errno));
        close(fd);
        return false;
    }
    ls->wake_fd = fd;
    return true;
}

/* Empty the wake socket (its frames are copies: the main socket has each one). */
static void wake_drain(lockstep_t *ls)
{
    struct can_frame cf;
    while (recv(ls->wake_fd, &cf, sizeof cf, MSG_DONTWAIT) > 0) {
    }
}

void lockstep_free(lockstep_t *ls)
{
    if (ls->signals_blocked)
        sigprocmask(SIG_SETMASK, &ls->signals_old, NULL);
    ls->signals_blocked = false;
    if (ls->wake_fd >= 0)
        close(ls->wake_fd);
    ls->wake_fd = -1;
    free(ls->pending);
    ls->pending = NULL;
    ls->pending_cap = ls->pending_head = ls->pending_count = 0;
}

bool lockstep_take(lockstep_t *ls, const hal_can_frame_t *f, uint8_t node_id)
{
    if ((f->id & PROTO_MSG_MASK) != MSG_OF(DDRIVE_CAN_SIM_STEP_FRAME_ID))
        return false;
    uint32_t node = (uint32_t)f->id >> PROTO_MSG_BITS;
    if (node != PROTO_NODE_BROADCAST && node != node_id)
        return false;
    if (!ls->enabled) {
        if (ls->ignored_off++ == 0)
            fprintf(stderr, "ddrive-sim: SIM_STEP ignored: this simulator runs without "
                            "--lockstep (counted)\n");
        return true;
    }
    struct ddrive_can_sim_step_t m;
    if (f->dlc != DDRIVE_CAN_SIM_STEP_LENGTH ||
        ddrive_can_sim_step_unpack(&m, f->data, f->dlc) != 0 || m.steps == 0) {
        if (ls->ignored_zero++ == 0)
            fprintf(stderr, "ddrive-sim: SIM_STEP with 0 steps (or DLC %u, not %u) ignored "
                            "(counted)\n", (unsigned)f->dlc, (unsigned)DDRIVE_CAN_SIM_STEP_LENGTH);
        return true;
    }
    /* A grant read behind another only while one runs cannot happen: the socket
     * is not read during a grant. Adding keeps the count right all the same. */
    ls->remaining += m.steps;
    ls->last_seq = m.seq;
    ls->grants++;
    return true;
}

static bool pending_push(lockstep_t *ls, const hal_can_frame_t *f)
{
    if (ls->pending_count == ls->pending_cap) {
        if (ls->pending_cap >= LOCKSTEP_PENDING_MAX) {
            ls->pending_dropped++;
            return false;
        }
        uint32_t cap = ls->pending_cap ? 2u * ls->pending_cap : PENDING_CAP_MIN;
        hal_can_frame_t *p = malloc((size_t)cap * sizeof *p);
        if (p == NULL) {
            ls->pending_dropped++;
            return false;
        }
        for (uint32_t i = 0; i < ls->pending_count; i++)
            p[i] = ls->pending[(ls->pending_head + i) & (ls->pending_cap - 1u)];
        free(ls->pending);
        ls->pending = p;
        ls->pending_cap = cap;
        ls->pending_head = 0;
    }
    ls->pending[(ls->pending_head + ls->pending_count) & (ls->pending_cap - 1u)] = *f;
    ls->pending_count++;
    return true;
}

bool lockstep_pop(lockstep_t *ls, hal_can_frame_t *f)
{
    if (ls->pending_count == 0)
        return false;
    *f = ls->pending[ls->pending_head];
    ls->pending_head = (ls->pending_head + 1u) & (ls->pending_cap - 1u);
    ls->pending_count--;
    return true;
}

int lockstep_wait_grant(lockstep_t *ls, canlink_t *link, uint8_t node_id, uint64_t t_us,
                        volatile sig_atomic_t *stop)
{
    if (!ls->signals_blocked) {
        /* blocked from the check of *stop until ppoll unblocks them atomically: none
         * is missed; blocked while grants run too, so this is done once */
        sigset_t block;
        sigemptyset(&block);
        sigaddset(&block, SIGINT);
        sigaddset(&block, SIGTERM);
        sigprocmask(SIG_BLOCK, &block, &ls->signals_old);
        ls->signals_blocked = true;
    }
    bool told = false;
    while (ls->remaining == 0) {
        hal_can_frame_t f;
        int k = 0;
        /* First the wake socket, then the main one: a SIM_STEP that comes after the
         * main socket was read leaves its copy in the wake socket, and ppoll returns. */
        if (ls->wake_fd >= 0)
            wake_drain(ls);
        while (ls->remaining == 0 && (k = canlink_recv(link, &f)) == 1)
            if (!lockstep_take(ls, &f, node_id))
                (void)pending_push(ls, &f);
        if (ls->remaining > 0)
            break;
        if (k < 0)
            return -1;
        if (*stop)
            return 0;

        /* Sleep until a SIM_STEP or a signal. The notice's 10 s start again if ppoll
         * returns for anything else (rare): it comes after 10 s at least, and no clock
         * is read on the way of a grant. */
        struct timespec ts = { LOCKSTEP_IDLE_NOTICE_MS / 1000, (LOCKSTEP_IDLE_NOTICE_MS % 1000) * 1000000L };
        int r = canlink_wait(link, ls->wake_fd >= 0 ? ls->wake_fd : link->fd, told ? NULL : &ts,
                             &ls->signals_old);
        int saved = errno;
        if (*stop)
            return 0;
        if (r < 0 && saved != EINTR) {
            errno = saved;
            return -1;
        }
        if (r == 0 && !told) {
            fprintf(stderr, "ddrive-sim: lockstep: no SIM_STEP for %d s of wall time at simulated "
                            "time %llu.%06llu s; still waiting (SIGTERM or Ctrl-C ends the run)\n",
                    LOCKSTEP_IDLE_NOTICE_MS / 1000, (unsigned long long)(t_us / 1000000u),
                    (unsigned long long)(t_us % 1000000u));
            told = true;
        }
    }
    return 1;
}

bool lockstep_step_done(lockstep_t *ls)
{
    if (ls->remaining == 0)
        return false;
    return --ls->remaining == 0;
}

void lockstep_encode_clock(uint8_t node_id, uint64_t time_us, hal_can_frame_t *f)
{
    struct ddrive_can_sim_clock_t m = { .time_us = time_us };
    f->id = (uint16_t)((((uint32_t)node_id & 0x3Fu) << PROTO_MSG_BITS) |
                       MSG_OF(DDRIVE_CAN_SIM_CLOCK_FRAME_ID));
    f->dlc = (uint8_t)DDRIVE_CAN_SIM_CLOCK_LENGTH;
    memset(f->data, 0, sizeof f->data);
    (void)ddrive_can_sim_clock_pack(f->data, &m, sizeof f->data);
}

void lockstep_report(const lockstep_t *ls, const char *ifname)
{
    if (ls->ignored_zero || ls->ignored_off || ls->pending_dropped)
        fprintf(stderr, "ddrive-sim: %s: SIM_STEP ignored: %u with 0 steps or a bad DLC, %u without "
                        "--lockstep; %u frames dropped between grants (queue full)\n",
                ifname, (unsigned)ls->ignored_zero, (unsigned)ls->ignored_off,
                (unsigned)ls->pending_dropped);
}
