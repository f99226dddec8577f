/*
 * chan.c - the PIL channel on semihosting (docs/pil.md): SYS_OPEN of the two
 * pipes ddrive-sim hands QEMU, SYS_READ and SYS_WRITE on them. A semihosting
 * call is a BKPT 0xAB that QEMU serves in the vCPU's thread, so a step costs
 * one write and one read of a pipe on each side.
 */
#include <stddef.h>

#include "board.h"

#define SYS_OPEN 0x01u
#define SYS_WRITE 0x05u
#define SYS_READ 0x06u
#define SYS_EXIT 0x18u
#define SYS_OPEN_MODE_RB 1u
#define SYS_OPEN_MODE_WB 5u
#define ADP_STOPPED_APPLICATION_EXIT 0x20026u
#define ADP_STOPPED_RUNTIME_ERROR 0x20023u

#define CHAN_BUF 2048u

static int32_t fd_in = -1;
static int32_t fd_out = -1;
static uint8_t out[CHAN_BUF];
static uint32_t out_len;
static uint8_t in[CHAN_BUF];
static uint32_t in_len; /* bytes in in[] */
static uint32_t in_pos; /* next byte to take */

static uint32_t semihost(uint32_t op, const void *arg)
{
    register uint32_t r0 __asm("r0") = op;
    register const void *r1 __asm("r1") = arg;
    __asm volatile("bkpt 0xab" : "+r"(r0) : "r"(r1) : "memory");
    return r0;
}

static int32_t open_path(const char *path, uint32_t len, uint32_t mode)
{
    const uint32_t args[3] = { (uint32_t)(uintptr_t)path, mode, len };
    return (int32_t)semihost(SYS_OPEN, args);
}

bool chan_open(void)
{
    static const char path_in[] = "/proc/self/fd/3";  /* PIL_FD_IN (/dev/fd may be missing) */
    static const char path_out[] = "/proc/self/fd/4"; /* PIL_FD_OUT */
    fd_in = open_path(path_in, sizeof path_in - 1u, SYS_OPEN_MODE_RB);
    fd_out = open_path(path_out, sizeof path_out - 1u, SYS_OPEN_MODE_WB);
    return fd_in >= 0 && fd_out >= 0;
}

void chan_exit(bool ok)
{
    for (;;) {
        (void)semihost(SYS_EXIT, (const void *)(uintptr_t)(ok ? ADP_STOPPED_APPLICATION_EXIT
                                                              : ADP_STOPPED_RUNTIME_ERROR));
    }
}

void chan_flush(void)
{
    uint32_t done = 0;
    while (done < out_len) {
        const uint32_t args[3] = { (uint32_t)fd_out, (uint32_t)(uintptr_t)(out + done), out_len - done };
        uint32_t left = semihost(SYS_WRITE, args); /* bytes not written */
        if (left >= out_len - done) {
            chan_exit(false); /* the simulator is gone */
        }
        done = out_len - left;
    }
    out_len = 0;
}

static void put_bytes(const void *p, uint32_t len)
{
    const uint8_t *b = p;
    for (uint32_t i = 0; i < len; i++) {
        out[out_len + i] = b[i];
    }
    out_len += len;
}

void chan_put(uint16_t type, const void *a, uint32_t alen, const void *b, uint32_t blen)
{
    pil_hdr_t h = { .type = type, .len = (uint16_t)(alen + blen) };
    if (out_len + sizeof h + alen + blen > CHAN_BUF) {
        chan_flush();
    }
    put_bytes(&h, sizeof h);
    put_bytes(a, alen);
    put_bytes(b, blen);
}

/* Take len bytes of input into dst, reading the pipe as needed. */
static void take(void *dst, uint32_t len)
{
    uint8_t *d = dst;
    while (len > 0u) {
        if (in_pos == in_len) {
            in_pos = 0;
            in_len = 0;
            const uint32_t args[3] = { (uint32_t)fd_in, (uint32_t)(uintptr_t)in, CHAN_BUF };
            uint32_t left = semihost(SYS_READ, args); /* bytes not read */
            if (left >= CHAN_BUF) {
                chan_exit(false); /* end of input: the simulator is gone */
            }
            in_len = CHAN_BUF - left;
        }
        uint32_t n = in_len - in_pos < len ? in_len - in_pos : len;
        for (uint32_t i = 0; i < n; i++) {
            d[i] = in[in_pos + i];
        }
        in_pos += n;
        d += n;
        len -= n;
    }
}

void chan_get(pil_hdr_t *h, void *buf)
{
    chan_flush();
    take(h, sizeof *h);
    if (h->len > PIL_PAYLOAD_MAX) {
        pil_fault_t f = { .kind = PIL_FAULT_PROTOCOL, .pc = h->type, .lr = h->len };
        board_fatal(&f);
    }
    take(buf, h->len);
}
