/*
 * canlink.h - the simulator's SocketCAN link: raw AF_CAN sockets bound to an
 * interface (vcan0), non-blocking, classic frames only. One socket takes the
 * ESTOP ids alone (a CAN_RAW_FILTER: the controller's ESTOP FIFO), the other
 * every frame in bus order (the ordinary FIFO); both also send.
 * The second transport, socketcand over TCP (sim/socketcand.h), sits behind the
 * same functions: canlink_open_socketcand instead of canlink_open.
 */
#ifndef DDRIVE_SIM_CANLINK_H
#define DDRIVE_SIM_CANLINK_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>
#include <signal.h>
#include <time.h>

#include "hal.h"
#include "socketcand.h"

/* Frames canlink_send holds at most before it flushes them itself. */
#define CANLINK_TX_BATCH 256u

typedef struct {
    int fd;               /* raw CAN socket, -1 when closed */
    int estop_fd;         /* raw CAN socket filtered to estop_id, -1 when closed */
    uint16_t estop_id[2]; /* the ESTOP ids (canlink_set_estop_filter) */
    bool estop_set;       /* estop_id is valid */
    char ifname[32];      /* interface name, for messages */
    uint32_t tx_dropped;  /* frames not sent because the socket's queue was full */
    uint32_t rx_frames;   /* frames received */
    bool hold;            /* canlink_hold: sends wait in tx_held until canlink_flush */
    uint32_t tx_held_count;
    hal_can_frame_t tx_held[CANLINK_TX_BATCH];
    sockcand_t *sc;       /* the socketcand transport, or NULL for SocketCAN */
} canlink_t;

/* Open a raw CAN socket on ifname, bound, non-blocking. Returns true on success;
 * otherwise false with a message naming the interface and how to fix it in err
 * ("no such device vcan0: run `make vcan`"). */
__attribute__((warn_unused_result))
bool canlink_open(canlink_t *l, const char *ifname, char *err, size_t err_len);

/* Send one frame without blocking. Returns false (and counts it in tx_dropped)
 * when the socket's transmit queue is full or the write fails. */
bool canlink_send(canlink_t *l, const hal_can_frame_t *f);

/* Hold sent frames (true) until canlink_flush, which writes them in order with one
 * sendmmsg: with --lockstep nobody reads the bus while a grant runs, so a grant's
 * frames can leave together at its end (a system call each is dear in a guest
 * kernel). A full batch is flushed at once. false flushes and sends directly again. */
void canlink_hold(canlink_t *l, bool hold);

/* Write the held frames, in order; those the socket refuses count in tx_dropped. */
void canlink_flush(canlink_t *l);

/* Receive one frame without blocking: 1 = a frame in *f, 0 = none waiting,
 * -1 = error (errno set). Error frames, RTR and extended frames are skipped.
 * The ESTOP ids come here too, in their places: the ESTOP socket has a copy
 * of each (sim/rxorder.h delivers each once, in bus order). */
int canlink_recv(canlink_t *l, hal_can_frame_t *f);

/* Route classic data frames with id a or b to the ESTOP socket from now on
 * (until then it receives nothing). Returns false with errno set on failure. */
__attribute__((warn_unused_result))
bool canlink_set_estop_filter(canlink_t *l, uint16_t a, uint16_t b);

/* Receive one frame of the ESTOP socket without blocking, as canlink_recv
 * (not counted in rx_frames: the ordinary socket has the same frame). */
int canlink_recv_estop(canlink_t *l, hal_can_frame_t *f);

void canlink_close(canlink_t *l);

/* The bus as a socketcand server on addr:port (join: as a client of the server at
 * addr:port) named bus (docs/simulator.md §8). *bound_port is the port served. */
__attribute__((warn_unused_result))
bool canlink_open_socketcand(canlink_t *l, const char *bus, const char *addr, uint16_t port,
                             bool join, bool remote, uint16_t *bound_port, char *err,
                             size_t err_len);

/* True on SocketCAN (the kernel filters and sockets of lockstep.h exist there only). */
bool canlink_is_socketcan(const canlink_t *l);

/* The simulated time of the step now running: socketcand stamps frames with it. */
void canlink_set_time(canlink_t *l, uint64_t t_us);

/* Block as ppoll on fd (SocketCAN), or on the socketcand sockets: >0 something
 * to read, 0 ts passed, <0 error or signal (errno). */
int canlink_wait(canlink_t *l, int fd, const struct timespec *ts, const sigset_t *mask);

#endif /* DDRIVE_SIM_CANLINK_H */
