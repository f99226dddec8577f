/* canlink.c - raw AF_CAN socket (see canlink.h). */
#define _GNU_SOURCE /* sendmmsg */
#include "canlink.h"

#include <errno.h>
#include <fcntl.h>
#include <linux/can.h>
#include <linux/can/raw.h>
#include <net/if.h>
#include <poll.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/ioctl.h>
#include <sys/socket.h>
#include <unistd.h>

/* A raw CAN socket bound to ifname, non-blocking, or -1 with a message in err. */
static int open_socket(const char *ifname, char *err, size_t err_len)
{
    int fd = socket(PF_CAN, SOCK_RAW, CAN_RAW);
    if (fd < 0) {
        if (errno == EAFNOSUPPORT)
            snprintf(err, err_len,
                     "%s: this kernel has no SocketCAN (AF_CAN: %s): run under tools/vcan-run",
                     ifname, strerror(errno));
        else
            snprintf(err, err_len, "%s: socket(PF_CAN): %s", ifname, strerror(errno));
        return -1;
    }
    unsigned idx = if_nametoindex(ifname);
    if (idx == 0) {
        snprintf(err, err_len, "no such device %s: run `make vcan` (or tools/vcan-run -- ...)", ifname);
        goto err;
    }
    struct sockaddr_can addr;
    memset(&addr, 0, sizeof addr);
    addr.can_family = AF_CAN;
    addr.can_ifindex = (int)idx;
    if (bind(fd, (struct sockaddr *)&addr, sizeof addr) < 0) {
        snprintf(err, err_len, "%s: bind: %s", ifname, strerror(errno));
        goto err;
    }
    /* Ask to be told of error frames? No: a simulated controller has none. */
    int flags = fcntl(fd, F_GETFL, 0);
    if (flags < 0 || fcntl(fd, F_SETFL, flags | O_NONBLOCK) < 0) {
        snprintf(err, err_len, "%s: fcntl(O_NONBLOCK): %s", ifname, strerror(errno));
        goto err;
    }
    return fd;
err:
    close(fd);
    return -1;
}

bool canlink_open(canlink_t *l, const char *ifname, char *err, size_t err_len)
{
    memset(l, 0, sizeof *l);
    l->fd = l->estop_fd = -1;
    snprintf(l->ifname, sizeof l->ifname, "%s", ifname);
    if (strlen(ifname) >= IFNAMSIZ) {
        snprintf(err, err_len, "CAN interface name too long: %s", ifname);
        return false;
    }
    l->fd = open_socket(ifname, err, err_len);
    if (l->fd < 0)
        return false;
    l->estop_fd = open_socket(ifname, err, err_len);
    /* no filter at all: it receives nothing until canlink_set_estop_filter */
    if (l->estop_fd < 0 || setsockopt(l->estop_fd, SOL_CAN_RAW, CAN_RAW_FILTER, NULL, 0) < 0) {
        if (l->estop_fd >= 0)
            snprintf(err, err_len, "%s: CAN_RAW_FILTER: %s", ifname, strerror(errno));
        canlink_close(l);
        return false;
    }
    return true;
}

bool canlink_set_estop_filter(canlink_t *l, uint16_t a, uint16_t b)
{
    if (l->sc) {
        sockcand_set_estop(l->sc, a, b);
        l->estop_id[0] = a;
        l->estop_id[1] = b;
        l->estop_set = true;
        return true;
    }
    /* the whole id, and no extended or remote frame: classic data frames only */
    const canid_t mask = CAN_SFF_MASK | CAN_EFF_FLAG | CAN_RTR_FLAG;
    const struct can_filter flt[2] = { { .can_id = a & CAN_SFF_MASK, .can_mask = mask },
                                       { .can_id = b & CAN_SFF_MASK, .can_mask = mask } };
    if (setsockopt(l->estop_fd, SOL_CAN_RAW, CAN_RAW_FILTER, flt, sizeof flt) < 0)
        return false;
    l->estop_id[0] = a;
    l->estop_id[1] = b;
    l->estop_set = true;
    return true;
}

static void to_can_frame(const hal_can_frame_t *f, struct can_frame *cf)
{
    memset(cf, 0, sizeof *cf);
    cf->can_id = f->id & CAN_SFF_MASK;
    cf->len = f->dlc > 8 ? 8 : f->dlc;
    memcpy(cf->data, f->data, cf->len);
}

void canlink_hold(canlink_t *l, bool hold)
{
    if (!hold)
        canlink_flush(l);
    l->hold = hold;
}

void canlink_flush(canlink_t *l)
{
    if (l->sc) {
        sockcand_flush(l->sc);
        return;
    }
    struct can_frame cf[CANLINK_TX_BATCH]; /* 24 KiB of stack, at most */
    struct iovec iov[CANLINK_TX_BATCH];
    struct mmsghdr msg[CANLINK_TX_BATCH];
    const unsigned count = l->tx_held_count;
    l->tx_held_count = 0;
    for (unsigned i = 0; i < count; i++) {
        to_can_frame(&l->tx_held[i], &cf[i]);
        iov[i] = (struct iovec){ .iov_base = &cf[i], .iov_len = sizeof cf[i] };
        memset(&msg[i], 0, sizeof msg[i]);
        msg[i].msg_hdr.msg_iov = &iov[i];
        msg[i].msg_hdr.msg_iovlen = 1;
    }
    unsigned sent = 0;
    while (sent < count) {
        int n = sendmmsg(l->fd, &msg[sent], count - sent, 0);
        if (n <= 0) { /* refused: drop this one, try the rest (as single writes would) */
            l->tx_dropped++;
            sent++;
            continue;
        }
        sent += (unsigned)n;
    }
}

bool canlink_send(canlink_t *l, const hal_can_frame_t *f)
{
    if (l->sc) { /* buffered until canlink_flush, hold or not */
        if (sockcand_send(l->sc, f))
            return true;
        l->tx_dropped++;
        return false;
    }
    if (l->hold) {
        l->tx_held[l->tx_held_count++] = *f;
        if (l->tx_held_count == CANLINK_TX_BATCH)
            canlink_flush(l);
        return true;
    }
    struct can_frame cf;
    to_can_frame(f, &cf);
    ssize_t n = write(l->fd, &cf, sizeof cf);
    if (n != (ssize_t)sizeof cf) {
        l->tx_dropped++;
        return false;
    }
    return true;
}

/* One classic data frame from fd: 1, 0 (none waiting) or -1 (errno set). */
static int recv_from(int fd, hal_can_frame_t *f)
{
    for (;;) {
        struct can_frame cf;
        ssize_t n = read(fd, &cf, sizeof cf);
        if (n < 0)
            return (errno == EAGAIN || errno == EWOULDBLOCK) ? 0 : -1;
        if (n != (ssize_t)sizeof cf)
            continue; /* CAN FD or truncated: not ours */
        if (cf.can_id & (CAN_ERR_FLAG | CAN_RTR_FLAG | CAN_EFF_FLAG))
            continue;
        f->id = (uint16_t)(cf.can_id & CAN_SFF_MASK);
        f->dlc = cf.len > 8 ? 8 : cf.len;
        memset(f->data, 0, sizeof f->data);
        memcpy(f->data, cf.data, f->dlc);
        return 1;
    }
}

int canlink_recv(canlink_t *l, hal_can_frame_t *f)
{
    int k = l->sc ? sockcand_recv(l->sc, f, false) : recv_from(l->fd, f);
    if (k == 1)
        l->rx_frames++;
    return k;
}

int canlink_recv_estop(canlink_t *l, hal_can_frame_t *f)
{
    /* copies: the ordinary socket (or queue) counts each frame */
    return l->sc ? sockcand_recv(l->sc, f, true) : recv_from(l->estop_fd, f);
}

void canlink_close(canlink_t *l)
{
    if (l->sc) {
        sockcand_flush(l->sc);
        sockcand_close(l->sc);
        l->sc = NULL;
        return;
    }
    canlink_flush(l);
    if (l->fd >= 0)
        close(l->fd);
    if (l->estop_fd >= 0)
        close(l->estop_fd);
    l->fd = l->estop_fd = -1;
}

bool canlink_open_socketcand(canlink_t *l, const char *bus, const char *addr, uint16_t port,
                             bool join, bool remote, uint16_t *bound_port, char *err,
                             size_t err_len)
{
    memset(l, 0, sizeof *l);
    l->fd = l->estop_fd = -1;
    snprintf(l->ifname, sizeof l->ifname, "%s", bus);
    *bound_port = port;
    return join ? sockcand_join(&l->sc, bus, addr, port, err, err_len)
                : sockcand_serve(&l->sc, bus, addr, port, remote, bound_port, err, err_len);
}

bool canlink_is_socketcan(const canlink_t *l)
{
    return l->sc == NULL;
}

void canlink_set_time(canlink_t *l, uint64_t t_us)
{
    if (l->sc)
        sockcand_set_time(l->sc, t_us);
}

int canlink_wait(canlink_t *l, int fd, const struct timespec *ts, const sigset_t *mask)
{
    if (l->sc)
        return sockcand_wait(l->sc, ts, mask);
    struct pollfd pfd = { .fd = fd, .events = POLLIN, .revents = 0 };
    return ppoll(&pfd, 1, ts, mask);
}
