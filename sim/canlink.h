/*
 * canlink.h - the simulator's SocketCAN link: one raw AF_CAN socket bound to an
 * interface (vcan0), non-blocking, classic frames only.
 */
#ifndef DDRIVE_SIM_CANLINK_H
#define DDRIVE_SIM_CANLINK_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "hal.h"

typedef struct {
    int fd;               /* raw CAN socket, -1 when closed */
    char ifname[32];      /* interface name, for messages */
    uint32_t tx_dropped;  /* frames not sent because the socket's queue was full */
    uint32_t rx_frames;   /* frames received */
} canlink_t;

/* Open a raw CAN socket on ifname, bound, non-blocking. Returns true on success;
 * otherwise false with a message naming the interface and how to fix it in err
 * ("no such device vcan0: run `make vcan`"). */
__attribute__((warn_unused_result))
bool canlink_open(canlink_t *l, const char *ifname, char *err, size_t err_len);

/* Send one frame without blocking. Returns false (and counts it in tx_dropped)
 * when the socket's transmit queue is full or the write fails. */
bool canlink_send(canlink_t *l, const hal_can_frame_t *f);

/* Receive one frame without blocking: 1 = a frame in *f, 0 = none waiting,
 * -1 = error (errno set). Error frames, RTR and extended frames are skipped. */
int canlink_recv(canlink_t *l, hal_can_frame_t *f);

void canlink_close(canlink_t *l);

#endif /* DDRIVE_SIM_CANLINK_H */
