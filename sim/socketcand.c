/* socketcand.c - the bus over TCP, socketcand's protocol (see socketcand.h). */
#define _GNU_SOURCE /* accept4, ppoll, TCP_QUICKACK */
#include "socketcand.h"

#include <arpa/inet.h>
#include <errno.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <poll.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/socket.h>
#include <unistd.h>

#define ESTOPQ_MAX 1024u   /* ESTOP frames queued at most (they fold into one in the firmware) */
#define JOIN_TIMEOUT_MS 10000
#define FRAME_TEXT_MAX 64u /* "< frame 1FFFFFFF 18446744073709.551615 0011223344556677 >" */

typedef enum {
    PEER_FREE = 0,
    PEER_NOBUS,   /* greeted with "< hi >", waiting for "< open BUS >" */
    PEER_BCM,     /* bus open; no subscriptions: sends only */
    PEER_RAW,     /* every frame on the bus */
    UP_HI,        /* join: waiting for the server's "< hi >" */
    UP_OPEN,      /* join: "< open BUS >" sent */
    UP_RAW,       /* join: "< rawmode >" sent */
    UP_LIVE,      /* join: frames flow */
} peer_state_t;

typedef struct {
    int fd;                     /* TCP socket, -1 when free */
    peer_state_t state;
    bool dead;                  /* to be closed at the end of this service */
    bool in_msg;                /* inside "< ... " */
    bool in_skip;               /* the command is longer than SOCKCAND_LINE_MAX: skipped to '>' */
    uint32_t in_len;            /* bytes of the command so far */
    char in[SOCKCAND_LINE_MAX]; /* the command between '<' and '>' */
    char *out;                  /* unsent bytes out[out_off..out_len) */
    size_t out_off, out_len, out_cap;
    uint64_t holdoff_until_ns;  /* frames wait until then (0 = not held) */
    char name[48];              /* address:port, for log lines */
} peer_t;

typedef struct {
    hal_can_frame_t *f;
    uint32_t cap, head, count;
} ring_t;

struct sockcand {
    bool join;                  /* a client of another server (one peer: the server) */
    bool gone;                  /* join: the server closed the connection */
    bool serviced;              /* sockets serviced since the last sockcand_set_time */
    int listen_fd;              /* server: the listening socket, -1 in join */
    char bus[SOCKCAND_BUS_NAME_MAX + 1];
    uint64_t t_us;              /* simulated time: the stamp of frames sent now */
    uint16_t estop_id[2];
    bool estop_set;
    unsigned holdoffs;          /* peers in a holdoff now */
    ring_t q[2];                /* [0] ordinary frames for the firmware, [1] ESTOPs */
    uint32_t rx_dropped;        /* frames for the firmware lost to a full queue */
    uint32_t peers_dropped;     /* clients dropped: cannot keep up, or too many */
    peer_t peer[SOCKCAND_MAX_PEERS];
    struct pollfd pfd[SOCKCAND_MAX_PEERS + 1];
    unsigned pfd_peer[SOCKCAND_MAX_PEERS + 1]; /* pfd[i] is peer[pfd_peer[i]] (listen: ~0u) */
};

/* ------------------------------------------------------------------ parser */

static bool is_space(char c)
{
    return c == ' ' || c == '\t' || c == '\r' || c == '\n';
}

static int hex_val(char c)
{
    if (c >= '0' && c <= '9')
        return c - '0';
    if (c >= 'a' && c <= 'f')
        return c - 'a' + 10;
    if (c >= 'A' && c <= 'F')
        return c - 'A' + 10;
    return -1;
}

/* The next word of s[*i..n): its start and length (0 at the end). */
static size_t next_word(const char *s, size_t n, size_t *i, const char **w)
{
    while (*i < n && is_space(s[*i]))
        (*i)++;
    *w = s + *i;
    size_t start = *i;
    while (*i < n && !is_space(s[*i]))
        (*i)++;
    return *i - start;
}

static bool word_is(const char *w, size_t len, const char *lit)
{
    return strlen(lit) == len && memcmp(w, lit, len) == 0;
}

/* Hex w[0..len) into *v; false unless 1..8 hex digits. */
static bool parse_hex(const char *w, size_t len, uint32_t *v)
{
    if (len == 0 || len > 8)
        return false;
    uint32_t x = 0;
    for (size_t k = 0; k < len; k++) {
        int h = hex_val(w[k]);
        if (h < 0)
            return false;
        x = (x << 4) | (uint32_t)h;
    }
    *v = x;
    return true;
}

/* An id word: 8 digits is a 29-bit id, 1..3 an 11-bit one (socketcand's rule). */
static bool parse_id(const char *w, size_t len, sockcand_cmd_t *cmd)
{
    uint32_t id;
    if (!parse_hex(w, len, &id))
        return false;
    cmd->extended = len == 8;
    if (cmd->extended ? id > 0x1FFFFFFFu : (len > 3 || id > 0x7FFu))
        return false;
    cmd->id = id;
    return true;
}

static void bad(sockcand_cmd_t *cmd, const char *why)
{
    cmd->kind = SOCKCAND_CMD_BAD;
    cmd->why = why;
}

static void parse_send(const char *s, size_t n, size_t i, sockcand_cmd_t *cmd)
{
    const char *w;
    size_t len = next_word(s, n, &i, &w);
    if (!parse_id(w, len, cmd))
        return bad(cmd, "send: bad can_id");
    len = next_word(s, n, &i, &w);
    if (len != 1 || w[0] < '0' || w[0] > '8')
        return bad(cmd, "send: can_dlc must be 0..8");
    cmd->dlc = (uint8_t)(w[0] - '0');
    for (unsigned k = 0; k < cmd->dlc; k++) {
        uint32_t b;
        len = next_word(s, n, &i, &w);
        if (len == 0 || len > 2 || !parse_hex(w, len, &b))
            return bad(cmd, "send: fewer data bytes than can_dlc, or not hex");
        cmd->data[k] = (uint8_t)b;
    }
    if (next_word(s, n, &i, &w) != 0)
        return bad(cmd, "send: more data bytes than can_dlc");
    cmd->kind = SOCKCAND_CMD_SEND;
}

static void parse_frame(const char *s, size_t n, size_t i, sockcand_cmd_t *cmd)
{
    const char *w;
    size_t len = next_word(s, n, &i, &w);
    if (!parse_id(w, len, cmd))
        return bad(cmd, "frame: bad can_id");
    len = next_word(s, n, &i, &w);
    size_t dots = 0;
    for (size_t k = 0; k < len; k++)
        if (w[k] == '.')
            dots++;
        else if (w[k] < '0' || w[k] > '9')
            dots = 2;
    if (len == 0 || dots != 1)
        return bad(cmd, "frame: bad timestamp");
    len = next_word(s, n, &i, &w);
    if (len % 2 != 0 || len > 16)
        return bad(cmd, "frame: bad data");
    cmd->dlc = (uint8_t)(len / 2);
    for (unsigned k = 0; k < cmd->dlc; k++) {
        uint32_t b;
        if (!parse_hex(w + 2 * k, 2, &b))
            return bad(cmd, "frame: bad data");
        cmd->data[k] = (uint8_t)b;
    }
    if (next_word(s, n, &i, &w) != 0)
        return bad(cmd, "frame: trailing words");
    cmd->kind = SOCKCAND_CMD_FRAME;
}

void sockcand_parse(const char *s, size_t n, sockcand_cmd_t *cmd)
{
    static const char *const known[] = { "add", "update", "delete", "filter", "muxfilter",
                                         "subscribe", "unsubscribe", "controlmode", "isotpmode",
                                         "isotpconf", "sendpdu", "statistics", "stat", "pdu" };
    memset(cmd, 0, sizeof *cmd);
    size_t i = 0;
    const char *w;
    size_t len = next_word(s, n, &i, &w);
    const char *rest_w;
    size_t rest_i = i;
    bool alone = next_word(s, n, &rest_i, &rest_w) == 0;
    if (len == 0)
        return bad(cmd, "empty command");
    if (word_is(w, len, "send"))
        return parse_send(s, n, i, cmd);
    if (word_is(w, len, "frame"))
        return parse_frame(s, n, i, cmd);
    if (word_is(w, len, "open")) {
        size_t nl = next_word(s, n, &i, &w);
        const char *extra;
        if (nl == 0 || nl > SOCKCAND_BUS_NAME_MAX || next_word(s, n, &i, &extra) != 0)
            return bad(cmd, "open: one bus name of 1..16 characters");
        memcpy(cmd->name, w, nl);
        cmd->name[nl] = '\0';
        cmd->kind = SOCKCAND_CMD_OPEN;
        return;
    }
    if (word_is(w, len, "error")) {
        cmd->kind = SOCKCAND_CMD_ERROR;
        return;
    }
    static const struct {
        const char *word;
        sockcand_cmd_kind_t kind;
    } plain[] = { { "rawmode", SOCKCAND_CMD_RAWMODE }, { "bcmmode", SOCKCAND_CMD_BCMMODE },
                  { "echo", SOCKCAND_CMD_ECHO },       { "hi", SOCKCAND_CMD_HI },
                  { "ok", SOCKCAND_CMD_OK } };
    for (size_t k = 0; k < sizeof plain / sizeof plain[0]; k++)
        if (word_is(w, len, plain[k].word)) {
            if (!alone)
                return bad(cmd, "unexpected words after the command");
            cmd->kind = plain[k].kind;
            return;
        }
    for (size_t k = 0; k < sizeof known / sizeof known[0]; k++)
        if (word_is(w, len, known[k])) {
            cmd->kind = SOCKCAND_CMD_UNKNOWN;
            return;
        }
    bad(cmd, "unknown command");
}

size_t sockcand_format_frame(char *out, uint32_t id, bool extended, uint8_t dlc,
                             const uint8_t *data, uint64_t t_us)
{
    static const char hex[] = "0123456789ABCDEF";
    int n = extended ? snprintf(out, FRAME_TEXT_MAX, "< frame %08X ", (unsigned)(id & 0x1FFFFFFFu))
                     : snprintf(out, FRAME_TEXT_MAX, "< frame %03X ", (unsigned)(id & 0x7FFu));
    n += snprintf(out + n, FRAME_TEXT_MAX - (size_t)n, "%llu.%06llu ",
                  (unsigned long long)(t_us / 1000000u), (unsigned long long)(t_us % 1000000u));
    size_t len = (size_t)n;
    for (unsigned k = 0; k < dlc && k < 8u; k++) {
        out[len++] = hex[data[k] >> 4];
        out[len++] = hex[data[k] & 0xFu];
    }
    out[len++] = ' ';
    out[len++] = '>';
    out[len] = '\0';
    return len;
}

/* ------------------------------------------------------------------ queues */

static bool ring_init(ring_t *r, uint32_t cap)
{
    r->f = malloc((size_t)cap * sizeof *r->f);
    r->cap = cap;
    r->head = r->count = 0;
    return r->f != NULL;
}

static bool ring_push(ring_t *r, const hal_can_frame_t *f)
{
    if (r->count == r->cap)
        return false;
    r->f[(r->head + r->count) % r->cap] = *f;
    r->count++;
    return true;
}

static bool ring_pop(ring_t *r, hal_can_frame_t *f)
{
    if (r->count == 0)
        return false;
    *f = r->f[r->head];
    r->head = (r->head + 1u) % r->cap;
    r->count--;
    return true;
}

/* ------------------------------------------------------------------ peers */

static uint64_t wall_ns(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (uint64_t)ts.tv_sec * 1000000000u + (uint64_t)ts.tv_nsec;
}

static void peer_drop(sockcand_t *sc, peer_t *p, const char *why)
{
    if (p->dead)
        return;
    if (why != NULL) {
        fprintf(stderr, "ddrive-sim: socketcand: %s %s dropped: %s\n",
                sc->join ? "server" : "client", p->name, why);
        sc->peers_dropped++;
    }
    if (p->holdoff_until_ns) {
        p->holdoff_until_ns = 0;
        sc->holdoffs--;
    }
    p->dead = true;
    if (sc->join) {
        sc->gone = true;
        if (why == NULL)
            fprintf(stderr, "ddrive-sim: socketcand: server %s closed the connection\n", p->name);
    }
}

/* Append to p's output; a client that holds SOCKCAND_OUT_MAX unsent bytes is dropped. */
static void peer_put(sockcand_t *sc, peer_t *p, const char *s, size_t n)
{
    if (p->dead)
        return;
    if (p->out_off == p->out_len)
        p->out_off = p->out_len = 0;
    if (p->out_len - p->out_off + n > SOCKCAND_OUT_MAX) {
        peer_drop(sc, p, "it does not read what the bus sends (1 MiB unsent)");
        return;
    }
    if (p->out_len + n > p->out_cap) {
        if (p->out_off > 0) {
            memmove(p->out, p->out + p->out_off, p->out_len - p->out_off);
            p->out_len -= p->out_off;
            p->out_off = 0;
        }
        if (p->out_len + n > p->out_cap) {
            size_t cap = p->out_cap ? p->out_cap : 4096u;
            while (cap < p->out_len + n)
                cap *= 2u;
            char *o = realloc(p->out, cap);
            if (o == NULL) {
                peer_drop(sc, p, "out of memory");
                return;
            }
            p->out = o;
            p->out_cap = cap;
        }
    }
    memcpy(p->out + p->out_len, s, n);
    p->out_len += n;
}

static void peer_puts(sockcand_t *sc, peer_t *p, const char *s)
{
    peer_put(sc, p, s, strlen(s));
}

static void peer_write(sockcand_t *sc, peer_t *p)
{
    while (!p->dead && p->holdoff_until_ns == 0 && p->out_off < p->out_len) {
        ssize_t n = send(p->fd, p->out + p->out_off, p->out_len - p->out_off,
                         MSG_NOSIGNAL | MSG_DONTWAIT);
        if (n < 0) {
            if (errno != EAGAIN && errno != EWOULDBLOCK && errno != EINTR)
                peer_drop(sc, p, NULL);
            return;
        }
        p->out_off += (size_t)n;
    }
}

static void holdoff_end(sockcand_t *sc, peer_t *p)
{
    if (p->holdoff_until_ns) {
        p->holdoff_until_ns = 0;
        sc->holdoffs--;
    }
}

static void tune(int fd)
{
    int one = 1;
    (void)setsockopt(fd, IPPROTO_TCP, TCP_NODELAY, &one, sizeof one);
}

static void quickack(int fd)
{
#ifdef TCP_QUICKACK
    int one = 1;
    (void)setsockopt(fd, IPPROTO_TCP, TCP_QUICKACK, &one, sizeof one);
#else
    (void)fd;
#endif
}

static void name_of(const struct sockaddr_in *a, char *out, size_t len)
{
    char ip[INET_ADDRSTRLEN] = "?";
    (void)inet_ntop(AF_INET, &a->sin_addr, ip, sizeof ip);
    snprintf(out, len, "%s:%u", ip, (unsigned)ntohs(a->sin_port));
}

/* A frame on the bus from `from` (NULL: the firmware): to every other rawmode client
 * (server), and to the firmware's queues when it came from a client. */
static void bus_put(sockcand_t *sc, const peer_t *from, const sockcand_cmd_t *c)
{
    if (!sc->join) {
        char text[FRAME_TEXT_MAX];
        size_t n = 0; /* formatted for the first reader: none, no cost */
        for (unsigned k = 0; k < SOCKCAND_MAX_PEERS; k++) {
            peer_t *p = &sc->peer[k];
            if (p->fd < 0 || p == from || p->state != PEER_RAW)
                continue;
            if (n == 0)
                n = sockcand_format_frame(text, c->id, c->extended, c->dlc, c->data, sc->t_us);
            peer_put(sc, p, text, n);
        }
    }
    if (from == NULL || c->extended)
        return; /* the firmware's own frames do not come back; it takes 11-bit ids only */
    hal_can_frame_t f = { .id = (uint16_t)c->id, .dlc = c->dlc };
    memcpy(f.data, c->data, sizeof f.data);
    /* as the two sockets of canlink: every frame in bus order on the ordinary
     * queue, and a copy of each ESTOP on the ESTOP queue (sim/rxorder.h) */
    bool estop = sc->estop_set && (f.id == sc->estop_id[0] || f.id == sc->estop_id[1]);
    if (!ring_push(&sc->q[0], &f))
        sc->rx_dropped++;
    if (estop && !ring_push(&sc->q[1], &f))
        sc->rx_dropped++;
}

static void handle_server(sockcand_t *sc, peer_t *p, const sockcand_cmd_t *c)
{
    holdoff_end(sc, p); /* the client reads again: it has its "< ok >" */
    if (p->state == PEER_NOBUS) {
        if (c->kind != SOCKCAND_CMD_OPEN) {
            peer_puts(sc, p, "< error unknown command >");
        } else if (strcmp(c->name, sc->bus) != 0) {
            /* protocol.md: an error, and the connection is terminated */
            peer_puts(sc, p, "< error could not open bus >");
            peer_write(sc, p);
            peer_drop(sc, p, NULL);
        } else {
            peer_puts(sc, p, "< ok >");
            p->state = PEER_BCM;
        }
        return;
    }
    char line[SOCKCAND_LINE_MAX + 16];
    switch (c->kind) {
    case SOCKCAND_CMD_ECHO:
        peer_puts(sc, p, "< echo >");
        break;
    case SOCKCAND_CMD_SEND:
        bus_put(sc, p, c);
        break;
    case SOCKCAND_CMD_RAWMODE:
    case SOCKCAND_CMD_BCMMODE:
        p->state = c->kind == SOCKCAND_CMD_RAWMODE ? PEER_RAW : PEER_BCM;
        peer_puts(sc, p, "< ok >");
        if (p->state == PEER_RAW) {
            peer_write(sc, p); /* alone: python-can reads it with one recv() of its own */
            p->holdoff_until_ns = wall_ns() + (uint64_t)SOCKCAND_HOLDOFF_MS * 1000000u;
            sc->holdoffs++;
        }
        break;
    case SOCKCAND_CMD_BAD:
        snprintf(line, sizeof line, "< error %s >", c->why);
        peer_puts(sc, p, line);
        break;
    default:
        peer_puts(sc, p, "< error unknown command >");
        break;
    }
}

static void handle_join(sockcand_t *sc, peer_t *p, const sockcand_cmd_t *c)
{
    char line[64];
    switch (p->state) {
    case UP_HI:
        if (c->kind != SOCKCAND_CMD_HI)
            return peer_drop(sc, p, "no \"< hi >\" from the server");
        snprintf(line, sizeof line, "< open %s >", sc->bus);
        peer_puts(sc, p, line);
        p->state = UP_OPEN;
        break;
    case UP_OPEN:
    case UP_RAW:
        if (c->kind != SOCKCAND_CMD_OK)
            return peer_drop(sc, p, p->state == UP_OPEN ? "the server has no such bus"
                                                        : "the server refused rawmode");
        if (p->state == UP_OPEN)
            peer_puts(sc, p, "< rawmode >");
        p->state = p->state == UP_OPEN ? UP_RAW : UP_LIVE;
        break;
    default:
        if (c->kind == SOCKCAND_CMD_FRAME)
            bus_put(sc, p, c);
        break;
    }
}

/* Bytes from p: split into "< ... >" commands, bounded, garbage between skipped. */
static void peer_feed(sockcand_t *sc, peer_t *p, const char *b, size_t n)
{
    for (size_t k = 0; k < n && !p->dead; k++) {
        char ch = b[k];
        if (!p->in_msg) {
            if (ch == '<') {
                p->in_msg = true;
                p->in_skip = false;
                p->in_len = 0;
            }
            continue;
        }
        if (ch == '<') { /* a half command, then a new one: the half is lost */
            p->in_len = 0;
            p->in_skip = false;
            continue;
        }
        if (ch != '>') {
            if (p->in_len < SOCKCAND_LINE_MAX)
                p->in[p->in_len++] = ch;
            else
                p->in_skip = true;
            continue;
        }
        p->in_msg = false;
        if (p->in_skip) {
            if (!sc->join)
                peer_puts(sc, p, "< error command too long >");
            continue;
        }
        sockcand_cmd_t c;
        sockcand_parse(p->in, p->in_len, &c);
        if (sc->join)
            handle_join(sc, p, &c);
        else
            handle_server(sc, p, &c);
    }
}

static void peer_read(sockcand_t *sc, peer_t *p)
{
    char buf[4096];
    size_t total = 0;
    while (!p->dead && total < SOCKCAND_READ_MAX) {
        ssize_t n = recv(p->fd, buf, sizeof buf, MSG_DONTWAIT);
        if (n == 0 || (n < 0 && errno != EAGAIN && errno != EWOULDBLOCK && errno != EINTR)) {
            peer_drop(sc, p, NULL);
            return;
        }
        if (n < 0)
            break;
        quickack(p->fd); /* the kernel turns it off again: each read asks anew */
        total += (size_t)n;
        peer_feed(sc, p, buf, (size_t)n);
    }
}

static peer_t *peer_add(sockcand_t *sc, int fd, const char *name)
{
    for (unsigned k = 0; k < SOCKCAND_MAX_PEERS; k++) {
        peer_t *p = &sc->peer[k];
        if (p->fd < 0) {
            char *out = p->out;
            size_t cap = p->out_cap;
            memset(p, 0, sizeof *p);
            p->out = out;
            p->out_cap = cap;
            p->fd = fd;
            snprintf(p->name, sizeof p->name, "%s", name);
            return p;
        }
    }
    return NULL;
}

static void accept_all(sockcand_t *sc)
{
    for (unsigned k = 0; k < SOCKCAND_MAX_PEERS; k++) {
        struct sockaddr_in a;
        socklen_t alen = sizeof a;
        int fd = accept4(sc->listen_fd, (struct sockaddr *)&a, &alen, SOCK_NONBLOCK | SOCK_CLOEXEC);
        if (fd < 0)
            return;
        char name[48];
        name_of(&a, name, sizeof name);
        tune(fd);
        peer_t *p = peer_add(sc, fd, name);
        if (p == NULL) {
            static const char full[] = "< error too many clients >";
            (void)send(fd, full, sizeof full - 1, MSG_NOSIGNAL | MSG_DONTWAIT);
            close(fd);
            fprintf(stderr, "ddrive-sim: socketcand: client %s refused: %u clients already\n",
                    name, SOCKCAND_MAX_PEERS);
            sc->peers_dropped++;
            continue;
        }
        p->state = PEER_NOBUS;
        peer_puts(sc, p, "< hi >");
    }
}

static void reap(sockcand_t *sc)
{
    for (unsigned k = 0; k < SOCKCAND_MAX_PEERS; k++) {
        peer_t *p = &sc->peer[k];
        if (p->fd >= 0 && p->dead) {
            close(p->fd);
            p->fd = -1;
            p->state = PEER_FREE;
            p->out_off = p->out_len = 0;
        }
    }
}

/* pollfds for the listening socket and every peer; returns how many. */
static nfds_t build_pollfds(sockcand_t *sc)
{
    nfds_t n = 0;
    if (sc->listen_fd >= 0) {
        sc->pfd[n] = (struct pollfd){ .fd = sc->listen_fd, .events = POLLIN, .revents = 0 };
        sc->pfd_peer[n++] = ~0u;
    }
    for (unsigned k = 0; k < SOCKCAND_MAX_PEERS; k++) {
        peer_t *p = &sc->peer[k];
        if (p->fd < 0 || p->dead)
            continue;
        short ev = POLLIN;
        if (p->out_off < p->out_len && p->holdoff_until_ns == 0)
            ev = (short)(ev | POLLOUT);
        sc->pfd[n] = (struct pollfd){ .fd = p->fd, .events = ev, .revents = 0 };
        sc->pfd_peer[n++] = k;
    }
    return n;
}

/* Holdoffs that are over end; the wall time until the next one ends, ns (or UINT64_MAX). */
static uint64_t holdoffs_due(sockcand_t *sc)
{
    if (sc->holdoffs == 0)
        return UINT64_MAX;
    uint64_t now = wall_ns(), next = UINT64_MAX;
    for (unsigned k = 0; k < SOCKCAND_MAX_PEERS; k++) {
        peer_t *p = &sc->peer[k];
        if (p->fd < 0 || p->holdoff_until_ns == 0)
            continue;
        if (p->holdoff_until_ns <= now)
            holdoff_end(sc, p);
        else if (p->holdoff_until_ns - now < next)
            next = p->holdoff_until_ns - now;
    }
    return next;
}

static void write_all(sockcand_t *sc)
{
    for (unsigned k = 0; k < SOCKCAND_MAX_PEERS; k++)
        if (sc->peer[k].fd >= 0)
            peer_write(sc, &sc->peer[k]);
}

static void service(sockcand_t *sc)
{
    sc->serviced = true;
    nfds_t n = build_pollfds(sc);
    if (poll(sc->pfd, n, 0) > 0) {
        for (nfds_t i = 0; i < n; i++) {
            if (sc->pfd[i].revents == 0)
                continue;
            if (sc->pfd_peer[i] == ~0u)
                accept_all(sc);
            else if (sc->pfd[i].revents & (POLLIN | POLLHUP | POLLERR))
                peer_read(sc, &sc->peer[sc->pfd_peer[i]]);
        }
    }
    (void)holdoffs_due(sc);
    write_all(sc);
    reap(sc);
}

/* ------------------------------------------------------------------ the interface */

static sockcand_t *sc_new(const char *bus, bool join, char *err, size_t err_len)
{
    if (strlen(bus) > SOCKCAND_BUS_NAME_MAX) {
        snprintf(err, err_len, "socketcand: bus name %s is longer than %u characters", bus,
                 SOCKCAND_BUS_NAME_MAX);
        return NULL;
    }
    sockcand_t *sc = calloc(1, sizeof *sc);
    if (sc == NULL) {
        snprintf(err, err_len, "socketcand: out of memory");
        return NULL;
    }
    sc->join = join;
    sc->listen_fd = -1;
    snprintf(sc->bus, sizeof sc->bus, "%s", bus);
    for (unsigned k = 0; k < SOCKCAND_MAX_PEERS; k++)
        sc->peer[k].fd = -1;
    if (!ring_init(&sc->q[0], SOCKCAND_RXQ_MAX) || !ring_init(&sc->q[1], ESTOPQ_MAX)) {
        snprintf(err, err_len, "socketcand: out of memory");
        sockcand_close(sc);
        return NULL;
    }
    return sc;
}

static bool is_loopback(const struct in_addr *a)
{
    return (ntohl(a->s_addr) >> 24) == 127u;
}

bool sockcand_serve(sockcand_t **out, const char *bus, const char *addr, uint16_t port,
                    bool remote, uint16_t *bound_port, char *err, size_t err_len)
{
    struct sockaddr_in a;
    memset(&a, 0, sizeof a);
    a.sin_family = AF_INET;
    a.sin_port = htons(port);
    if (inet_pton(AF_INET, addr, &a.sin_addr) != 1) {
        snprintf(err, err_len, "--socketcand: %s is not an IPv4 address", addr);
        return false;
    }
    if (!is_loopback(&a.sin_addr)) {
        if (!remote) { /* sim_opts_parse says so first; a caller of this alone is held to it too */
            snprintf(err, err_len, "--socketcand: %s is not a loopback address (--socketcand-remote)", addr);
            return false;
        }
        fprintf(stderr, "ddrive-sim: warning: socketcand on %s: the protocol has no "
                        "authentication, anyone who reaches this port drives the robot\n", addr);
    }
    sockcand_t *sc = sc_new(bus, false, err, err_len);
    if (sc == NULL)
        return false;
    int fd = socket(AF_INET, SOCK_STREAM | SOCK_NONBLOCK | SOCK_CLOEXEC, 0);
    int one = 1;
    socklen_t alen = sizeof a;
    if (fd < 0 || setsockopt(fd, SOL_SOCKET, SO_REUSEADDR, &one, sizeof one) < 0 ||
        bind(fd, (struct sockaddr *)&a, sizeof a) < 0 || listen(fd, 128) < 0 ||
        getsockname(fd, (struct sockaddr *)&a, &alen) < 0) {
        snprintf(err, err_len, "--socketcand %s:%u: %s", addr, (unsigned)port, strerror(errno));
        if (fd >= 0)
            close(fd);
        sockcand_close(sc);
        return false;
    }
    sc->listen_fd = fd;
    *bound_port = ntohs(a.sin_port);
    *out = sc;
    return true;
}

bool sockcand_join(sockcand_t **out, const char *bus, const char *host, uint16_t port,
                   char *err, size_t err_len)
{
    struct sockaddr_in a;
    memset(&a, 0, sizeof a);
    a.sin_family = AF_INET;
    a.sin_port = htons(port);
    if (inet_pton(AF_INET, host, &a.sin_addr) != 1) {
        snprintf(err, err_len, "--socketcand-join: %s is not an IPv4 address", host);
        return false;
    }
    sockcand_t *sc = sc_new(bus, true, err, err_len);
    if (sc == NULL)
        return false;
    int fd = socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
    if (fd < 0 || connect(fd, (struct sockaddr *)&a, sizeof a) < 0) {
        snprintf(err, err_len, "--socketcand-join %s:%u: %s", host, (unsigned)port, strerror(errno));
        if (fd >= 0)
            close(fd);
        sockcand_close(sc);
        return false;
    }
    tune(fd);
    char name[48];
    name_of(&a, name, sizeof name);
    peer_t *p = peer_add(sc, fd, name);
    p->state = UP_HI;
    const uint64_t until = wall_ns() + (uint64_t)JOIN_TIMEOUT_MS * 1000000u;
    while (p->state != UP_LIVE && !p->dead) {
        uint64_t now = wall_ns();
        if (now >= until)
            break;
        struct pollfd pfd = { .fd = fd, .events = POLLIN, .revents = 0 };
        if (poll(&pfd, 1, (int)((until - now) / 1000000u) + 1) > 0)
            peer_read(sc, p);
        peer_write(sc, p);
    }
    if (p->state != UP_LIVE) {
        snprintf(err, err_len, "--socketcand-join %s:%u: no socketcand rawmode handshake on bus %s "
                               "(is it a ddrive-sim --socketcand with --channel %s?)",
                 host, (unsigned)port, bus, bus);
        sockcand_close(sc);
        return false;
    }
    *out = sc;
    return true;
}

void sockcand_set_time(sockcand_t *sc, uint64_t t_us)
{
    sc->t_us = t_us;
    sc->serviced = false;
}

void sockcand_set_estop(sockcand_t *sc, uint16_t a, uint16_t b)
{
    sc->estop_id[0] = a;
    sc->estop_id[1] = b;
    sc->estop_set = true;
}

bool sockcand_send(sockcand_t *sc, const hal_can_frame_t *f)
{
    sockcand_cmd_t c = { .kind = SOCKCAND_CMD_SEND, .id = f->id & 0x7FFu,
                         .dlc = f->dlc > 8 ? 8 : f->dlc };
    memcpy(c.data, f->data, c.dlc);
    if (!sc->join) {
        bus_put(sc, NULL, &c);
        return true;
    }
    peer_t *up = &sc->peer[0];
    if (up->fd < 0 || up->dead)
        return false;
    char line[64];
    int n = snprintf(line, sizeof line, "< send %03X %u", (unsigned)c.id, (unsigned)c.dlc);
    for (unsigned k = 0; k < c.dlc; k++)
        n += snprintf(line + n, sizeof line - (size_t)n, " %02X", c.data[k]);
    snprintf(line + n, sizeof line - (size_t)n, " >");
    peer_puts(sc, up, line);
    return true;
}

void sockcand_flush(sockcand_t *sc)
{
    if (!sc->serviced)
        service(sc); /* a --replay run reads no frame: clients are accepted here */
    else {
        (void)holdoffs_due(sc);
        write_all(sc);
        reap(sc);
    }
}

int sockcand_recv(sockcand_t *sc, hal_can_frame_t *f, bool estop)
{
    ring_t *q = &sc->q[estop ? 1 : 0];
    if (q->count == 0 && !sc->serviced)
        service(sc);
    if (ring_pop(q, f))
        return 1;
    if (sc->gone) {
        errno = ECONNRESET;
        return -1;
    }
    return 0;
}

int sockcand_wait(sockcand_t *sc, const struct timespec *ts, const sigset_t *mask)
{
    const uint64_t limit_ns = ts ? (uint64_t)ts->tv_sec * 1000000000u + (uint64_t)ts->tv_nsec
                                 : UINT64_MAX;
    const uint64_t start = ts ? wall_ns() : 0;
    for (;;) {
        sc->serviced = false; /* whatever happens, the next recv looks again */
        uint64_t left = limit_ns;
        if (ts) {
            uint64_t spent = wall_ns() - start;
            left = spent >= limit_ns ? 0 : limit_ns - spent;
        }
        uint64_t hold = holdoffs_due(sc);
        write_all(sc); /* what a holdoff that just ended releases */
        uint64_t wait = hold < left ? hold : left;
        struct timespec w = { .tv_sec = (time_t)(wait / 1000000000u),
                              .tv_nsec = (long)(wait % 1000000000u) };
        nfds_t n = build_pollfds(sc);
        int r = ppoll(sc->pfd, n, wait == UINT64_MAX ? NULL : &w, mask);
        if (r != 0 || wait == left)
            return r;
    }
}

uint32_t sockcand_rx_dropped(const sockcand_t *sc)
{
    return sc->rx_dropped;
}

uint32_t sockcand_peers_dropped(const sockcand_t *sc)
{
    return sc->peers_dropped;
}

void sockcand_close(sockcand_t *sc)
{
    if (sc == NULL)
        return;
    write_all(sc); /* the last frames, if the sockets take them now */
    for (unsigned k = 0; k < SOCKCAND_MAX_PEERS; k++) {
        if (sc->peer[k].fd >= 0)
            close(sc->peer[k].fd);
        free(sc->peer[k].out);
    }
    if (sc->listen_fd >= 0)
        close(sc->listen_fd);
    free(sc->q[0].f);
    free(sc->q[1].f);
    free(sc);
}
