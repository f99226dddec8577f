/*
 * socketcand.h - the simulator's bus over TCP: a socketcand server (the protocol of
 * linux-can/socketcand, doc/protocol.md, rawmode), or a client of one (--socketcand-join).
 * canlink.c uses it as its second transport beside SocketCAN (docs/simulator.md §8).
 *
 * Server: every frame a client sends reaches every other client in rawmode, and the
 * firmware, in the order the server reads them; every frame the firmware sends
 * reaches every client. So every client sees one order, the firmware's. Frames are
 * stamped with simulated time. Poll based, non-blocking, one thread.
 * Join: the simulator is one client of another simulator's server; it sends what
 * its firmware sends and hands the firmware every frame it receives.
 */
#ifndef DDRIVE_SIM_SOCKETCAND_H
#define DDRIVE_SIM_SOCKETCAND_H

#include <signal.h>
#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>
#include <time.h>

#include "hal.h"

#define SOCKCAND_MAX_PEERS 128u         /* clients at once; one more is told so and closed */
#define SOCKCAND_LINE_MAX 256u          /* bytes of one "< ... >" command at most */
#define SOCKCAND_OUT_MAX (1u << 20)     /* unsent bytes a client may hold; past that it is dropped */
#define SOCKCAND_READ_MAX 65536u        /* bytes read from one client per service, at most */
#define SOCKCAND_RXQ_MAX 65536u         /* frames queued for the firmware; past that dropped */
#define SOCKCAND_HOLDOFF_MS 100         /* after "< ok >" to rawmode, frames wait this long or
                                           until the client's next command (python-can reads
                                           that "< ok >" with one recv of its own) */
#define SOCKCAND_BUS_NAME_MAX 16u       /* protocol.md: a bus name is at most 16 characters */

/* A command the server understands, parsed from the text between '<' and '>'. */
typedef enum {
    SOCKCAND_CMD_BAD = 0,   /* not a command (message in .why) */
    SOCKCAND_CMD_OPEN,      /* open NAME */
    SOCKCAND_CMD_RAWMODE,   /* rawmode */
    SOCKCAND_CMD_BCMMODE,   /* bcmmode */
    SOCKCAND_CMD_ECHO,      /* echo */
    SOCKCAND_CMD_SEND,      /* send ID DLC [BYTE]... */
    SOCKCAND_CMD_FRAME,     /* frame ID SECS.USECS HEX (what a server sends; a joined simulator reads it) */
    SOCKCAND_CMD_HI,        /* hi */
    SOCKCAND_CMD_OK,        /* ok */
    SOCKCAND_CMD_ERROR,     /* error ... (from a server) */
    SOCKCAND_CMD_UNKNOWN,   /* a word the protocol has that this server does not do */
} sockcand_cmd_kind_t;

typedef struct {
    sockcand_cmd_kind_t kind;
    uint32_t id;            /* SEND/FRAME: the identifier */
    bool extended;          /* SEND/FRAME: 8 hex digits, a 29-bit id */
    uint8_t dlc;            /* SEND/FRAME: 0..8 */
    uint8_t data[8];        /* SEND/FRAME */
    char name[SOCKCAND_BUS_NAME_MAX + 1]; /* OPEN */
    const char *why;        /* BAD: why, a static string */
} sockcand_cmd_t;

/* Parse one command: s[0..n) is the text between '<' and '>' (no brackets). Never
 * reads past n; total on every input (the fuzz target's contract). */
void sockcand_parse(const char *s, size_t n, sockcand_cmd_t *cmd);

/* Format f as rawmode's "< frame ID SECS.USECS DATA >" at simulated time t_us, as
 * socketcand does (3 or 8 upper-case hex digits, data padded upper-case hex, no
 * spaces); returns the length written (out has room for 64 bytes). */
size_t sockcand_format_frame(char *out, uint32_t id, bool extended, uint8_t dlc,
                             const uint8_t *data, uint64_t t_us);

typedef struct sockcand sockcand_t;

/* Serve bus `bus` on addr:port (IPv4, port 0 = a free one). Refuses a non-loopback
 * address unless remote. On success *sc is the server and bound_port its port. */
__attribute__((warn_unused_result))
bool sockcand_serve(sockcand_t **sc, const char *bus, const char *addr, uint16_t port,
                    bool remote, uint16_t *bound_port, char *err, size_t err_len);

/* Join the server at host:port as a rawmode client of bus `bus` (the handshake is
 * done here, blocking, for at most 10 s of wall time). */
__attribute__((warn_unused_result))
bool sockcand_join(sockcand_t **sc, const char *bus, const char *host, uint16_t port,
                   char *err, size_t err_len);

/* Simulated time now, us: the stamp of every frame sent from now on. */
void sockcand_set_time(sockcand_t *sc, uint64_t t_us);

/* Route classic ids a and b to the ESTOP queue (canlink_set_estop_filter). */
void sockcand_set_estop(sockcand_t *sc, uint16_t a, uint16_t b);

/* The firmware's frame f onto the bus (buffered until sockcand_flush). */
bool sockcand_send(sockcand_t *sc, const hal_can_frame_t *f);

/* Accept, read and answer clients, and write what is buffered; never blocks. */
void sockcand_flush(sockcand_t *sc);

/* The next frame for the firmware, ordinary or ESTOP queue: 1 with *f, 0 none,
 * -1 the bus is gone (join: the server closed; errno set). Services the sockets
 * once per step (sockcand_set_time) when the queue is empty. */
int sockcand_recv(sockcand_t *sc, hal_can_frame_t *f, bool estop);

/* Block until a client has something to read (or can take what waits for it), a
 * signal (mask as ppoll's), or ts of wall time (NULL = no limit): as ppoll's
 * result (0 = ts passed). */
int sockcand_wait(sockcand_t *sc, const struct timespec *ts, const sigset_t *mask);

/* Counters for the exit summary. */
uint32_t sockcand_rx_dropped(const sockcand_t *sc);
uint32_t sockcand_peers_dropped(const sockcand_t *sc);

/* Close every socket and free *sc. */
void sockcand_close(sockcand_t *sc);

#endif /* DDRIVE_SIM_SOCKETCAND_H */
