/* canlink.c - raw AF_CAN socket (see canlink.h). */
#include "canlink.h"

#include <errno.h>
#include <fcntl.h>
#include <linux/can.h>
#include <linux/can/raw.h>
#include <net/if.h>
#include <stdio.h>
#include <string.h>
#include <sys/ioctl.h>
#include <sys/socket.h>
#include <unistd.h>

bool canlink_open(canlink_t *l, const char *ifname, char *err, size_t err_len)
{
    memset(l, 0, sizeof *l);
    l->fd = -1;
    snprintf(l->ifname, sizeof l->ifname, "%s", ifname);
    if (strlen(ifname) >= IFNAMSIZ) {
        snprintf(err, err_len, "CAN interface name too long: %s", ifname);
        return false;
    }
    int fd = socket(PF_CAN, SOCK_RAW, CAN_RAW);
    if (fd < 0) {
        if (errno == EAFNOSUPPORT)
            snprintf(err, err_len,
                     "%s: this kernel has no SocketCAN (AF_CAN: %s): run under tools/vcan-run",
                     ifname, strerror(errno));
        else
            snprintf(err, err_len, "%s: socket(PF_CAN): %s", ifname, strerror(errno));
        return false;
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
    l->fd = fd;
    return true;
err:
    close(fd);
    return false;
}

bool canlink_send(canlink_t *l, const hal_can_frame_t *f)
{
    struct can_frame cf;
    memset(&cf, 0, sizeof cf);
    cf.can_id = f->id & CAN_SFF_MASK;
    cf.len = f->dlc > 8 ? 8 : f->dlc;
    memcpy(cf.data, f->data, cf.len);
    ssize_t n = write(l->fd, &cf, sizeof cf);
    if (n != (ssize_t)sizeof cf) {
        l->tx_dropped++;
        return false;
    }
    return true;
}

int canlink_recv(canlink_t *l, hal_can_frame_t *f)
{
    for (;;) {
        struct can_frame cf;
        ssize_t n = read(l->fd, &cf, sizeof cf);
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
        l->rx_frames++;
        return 1;
    }
}

void canlink_close(canlink_t *l)
{
    if (l->fd >= 0)
        close(l->fd);
    l->fd = -1;
}
