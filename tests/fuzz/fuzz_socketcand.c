/*
 * fuzz_socketcand.c - libFuzzer target: the socketcand server's line parser and command
 * handling (sim/socketcand.c, docs/simulator.md §8) on any bytes a client may send.
 *
 * The input is parsed as one command (sockcand_parse, between '<' and '>'), then fed
 * as a client's byte stream, split in two reads at the input's first byte, into a
 * server peer in state NOBUS of one server kept from input to input (so open, rawmode, send... all get reached): what must
 * hold is that nothing crashes, reads out of bounds or grows without bound (ASan,
 * UBSan), whatever the bytes. The server's static functions are reached by building
 * sim/socketcand.c into this file.
 */
#include "../../sim/socketcand.c"

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    sockcand_cmd_t cmd;
    sockcand_parse((const char *)data, size, &cmd);
    if (cmd.kind == SOCKCAND_CMD_BAD && cmd.why == NULL)
        __builtin_trap(); /* every BAD says why */
    if (cmd.kind == SOCKCAND_CMD_SEND && cmd.dlc > 8)
        __builtin_trap();

    static sockcand_t *sc; /* one server for every input (its queues are large) */
    char err[128];
    if (sc == NULL && (sc = sc_new("vcan0", false, err, sizeof err)) == NULL)
        return 0;
    sc->q[0].head = sc->q[0].count = sc->q[1].head = sc->q[1].count = 0;
    sc->holdoffs = 0;
    int sv[2];
    if (socketpair(AF_UNIX, SOCK_STREAM | SOCK_NONBLOCK, 0, sv) == 0) {
        peer_t *p = peer_add(sc, sv[0], "fuzz");
        p->state = PEER_NOBUS;
        size_t cut = size ? data[0] % (size + 1) : 0;
        peer_feed(sc, p, (const char *)data, cut);
        peer_feed(sc, p, (const char *)data + cut, size - cut);
        if (p->in_len > SOCKCAND_LINE_MAX || p->out_len - p->out_off > SOCKCAND_OUT_MAX)
            __builtin_trap();
        hal_can_frame_t f;
        while (ring_pop(&sc->q[0], &f) || ring_pop(&sc->q[1], &f))
            if (f.dlc > 8 || f.id > 0x7FFu)
                __builtin_trap();
        close(sv[1]);
        p->dead = true;
        reap(sc); /* closes sv[0] */
    }
    return 0;
}
