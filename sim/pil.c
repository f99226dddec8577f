/*
 * pil.c - the firmware in this process or in QEMU (pil.h, docs/pil.md).
 *
 * With --pil, QEMU runs the image deterministically (-icount: virtual time is
 * the instruction count, sleep=off: no wall clock reaches the guest) and the
 * guest talks to this process over two pipes it opens by semihosting, handed
 * to QEMU as fds PIL_FD_IN and PIL_FD_OUT. Each control step is one STEP
 * written and one DONE read; the frames received since the last step go
 * before it as EVENTS. The guest's NVM and (when the bus may refuse them) CAN
 * sends are served here by hal_sim, in the order the guest makes them, so
 * every side effect is the host build's.
 */
#include "pil.h"

#include <errno.h>
#include <fcntl.h>
#include <signal.h>
#include <spawn.h>
#include <stdlib.h>
#include <string.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

#include "../firmware/board/pil/pil_proto.h"

extern char **environ;

#define PIL_BUF 8192u
#define PIL_CFSR_MSTKERR (1u << 4)  /* M4 CFSR: MemManage while stacking */
#define PIL_CFSR_STKERR (1u << 12)  /* M4 CFSR: BusFault while stacking */
#define PIL_PINGS 2000u /* round trips timed for --pil-stats: the channel's cost alone */

struct pil {
    pid_t pid;                      /* QEMU */
    int to_fd;                      /* write: simulator -> guest */
    int from_fd;                    /* read: guest -> simulator */
    int err_fd;                     /* read: QEMU's stderr */
    hal_t *hal;                     /* answers the guest's HAL calls */
    const char *elf;
    const char *machine;
    uint8_t in[PIL_BUF];            /* from the guest */
    size_t in_len, in_pos;
    uint8_t out[PIL_BUF];           /* to the guest, not yet written */
    size_t out_len;
    pil_event_t ev[PIL_EVENTS_MAX]; /* received since the last EVENTS */
    uint32_t ev_count;
    uint8_t msg[PIL_PAYLOAD_MAX + 8u]; /* one payload from the guest */
    fw_status_t status;             /* fw_get_status after the last step */
    pil_hello_t hello;
    double insn_per_tick;           /* from HELLO's calibration */
    uint32_t *insns;                /* instructions of each step, for the summary */
    size_t steps, steps_cap;
    FILE *stats;                    /* --pil-stats, or NULL */
    uint32_t now_us;                /* the step being run, for error lines */
    double ping_us;                 /* mean PING round trip, us (--pil-stats), or 0 */
    unsigned trigger;               /* --pil-trigger kind, 0 = none */
    uint32_t trigger_us;            /* ... at the first step at or after this time */
    bool failed;
};

/* ---------------------------------------------------------------- ELF attributes */

static uint32_t rd32(const uint8_t *p)
{
    return (uint32_t)p[0] | (uint32_t)p[1] << 8 | (uint32_t)p[2] << 16 | (uint32_t)p[3] << 24;
}

static uint32_t rd16(const uint8_t *p)
{
    return (uint32_t)p[0] | (uint32_t)p[1] << 8;
}

static uint32_t uleb(const uint8_t **p, const uint8_t *end)
{
    uint32_t v = 0;
    for (unsigned shift = 0; *p < end && shift < 32; shift += 7) {
        uint8_t b = *(*p)++;
        v |= (uint32_t)(b & 0x7Fu) << shift;
        if (!(b & 0x80u))
            break;
    }
    return v;
}

/* Tag_CPU_arch of the "aeabi" file attributes (ARM IHI 0045), or -1. */
static int cpu_arch(const uint8_t *a, size_t n)
{
    if (n < 1 || a[0] != 'A')
        return -1;
    const uint8_t *end = a + n, *p = a + 1;
    while (p + 4 <= end) {
        uint32_t len = rd32(p);
        const uint8_t *sub_end = p + len;
        if (len < 4 || sub_end > end)
            return -1;
        const uint8_t *q = p + 4;
        if (strncmp((const char *)q, "aeabi", (size_t)(sub_end - q)) == 0) {
            q += 6;
            while (q < sub_end) {
                uint32_t tag = uleb(&q, sub_end);
                if (q + 4 > sub_end)
                    return -1;
                uint32_t size = rd32(q);
                const uint8_t *t_end = q - 1 + size; /* size counts the tag byte */
                q += 4;
                if (tag != 1 || t_end > sub_end) { /* not Tag_File: skip */
                    q = t_end;
                    continue;
                }
                while (q < t_end) {
                    uint32_t t = uleb(&q, t_end);
                    if (t == 6)
                        return (int)uleb(&q, t_end);
                    if (t == 4 || t == 5 || t == 67 || (t > 32 && (t & 1u))) { /* strings */
                        while (q < t_end && *q)
                            q++;
                        q++;
                    } else if (t == 32) {
                        (void)uleb(&q, t_end);
                        while (q < t_end && *q)
                            q++;
                        q++;
                    } else {
                        (void)uleb(&q, t_end);
                    }
                }
            }
        }
        p = sub_end;
    }
    return -1;
}

const char *pil_machine_for(const char *elf, char *err, size_t err_len)
{
    FILE *f = fopen(elf, "rb");
    if (!f) {
        snprintf(err, err_len, "--pil %s: %s", elf, strerror(errno));
        return NULL;
    }
    const char *machine = NULL;
    uint8_t eh[52];
    if (fread(eh, 1, sizeof eh, f) != sizeof eh || memcmp(eh, "\177ELF", 4) != 0 || eh[4] != 1 ||
        rd16(eh + 18) != 40 /* EM_ARM */) {
        snprintf(err, err_len, "--pil %s: not a 32-bit ARM ELF file", elf);
        goto out;
    }
    uint32_t shoff = rd32(eh + 32), shentsize = rd16(eh + 46), shnum = rd16(eh + 48);
    int arch = -1;
    for (uint32_t i = 0; i < shnum && arch < 0; i++) {
        uint8_t sh[40];
        if (fseek(f, (long)(shoff + i * shentsize), SEEK_SET) != 0 || fread(sh, 1, sizeof sh, f) != sizeof sh)
            break;
        if (rd32(sh + 4) != 0x70000003u) /* SHT_ARM_ATTRIBUTES */
            continue;
        uint32_t off = rd32(sh + 16), size = rd32(sh + 20);
        uint8_t *a = size <= 65536u ? malloc(size) : NULL;
        if (a && fseek(f, (long)off, SEEK_SET) == 0 && fread(a, 1, size, f) == size)
            arch = cpu_arch(a, size);
        free(a);
    }
    if (arch == 11 || arch == 12) /* v6-M, v6S-M: Cortex-M0/M0+ */
        machine = "microbit";
    else if (arch == 10 || arch == 13) /* v7 (M3), v7E-M (M4) */
        machine = "mps2-an386";
    else
        snprintf(err, err_len, "--pil %s: no Cortex-M0 or M4 build attributes (Tag_CPU_arch %d)", elf, arch);
out:
    fclose(f);
    return machine;
}

/* ---------------------------------------------------------------- the channel */

/* What QEMU wrote on its stderr (after it exited), NUL-terminated. */
static void qemu_said(pil_t *p, char *buf, size_t len)
{
    size_t got = 0;
    ssize_t n;
    while (got + 1 < len && (n = read(p->err_fd, buf + got, len - 1 - got)) > 0)
        got += (size_t)n;
    buf[got] = '\0';
}

/* The value after "KEY=" in QEMU's register dump, or 0. */
static unsigned long reg(const char *dump, const char *key)
{
    const char *at = strstr(dump, key);
    return at ? strtoul(at + strlen(key), NULL, 16) : 0ul;
}

/* The guest is gone: say so once, with what QEMU said and how it ended. A
 * lockup (a fault while handling one) is QEMU's "fatal: Lockup", with the
 * core's registers dumped after it. */
static void guest_died(pil_t *p, const char *how)
{
    if (p->failed)
        return;
    p->failed = true;
    char said[4096];
    int st = 0;
    if (p->pid > 0 && waitpid(p->pid, &st, 0) == p->pid)
        p->pid = -1;
    qemu_said(p, said, sizeof said);
    const char *fatal = strstr(said, "qemu: fatal: ");
    if (fatal) {
        fatal += strlen("qemu: fatal: ");
        int flen = (int)strcspn(fatal, "\n");
        fprintf(stderr,
                "ddrive-sim: --pil %s: guest %s at t=%u us: PC 0x%08lx LR 0x%08lx xPSR 0x%08lx SP 0x%08lx "
                "(QEMU: %.*s)\n",
                p->elf,
                !p->hello.magic ? "stopped before its HELLO (not a PIL image? make firmware-pil)"
                : strncmp(fatal, "Lockup", 6) == 0 ? "lockup (a fault while handling a fault)" : "stopped",
                p->now_us, reg(said, "R15="), reg(said, "R14="), reg(said, "XPSR="), reg(said, "R13="), flen,
                fatal);
        return;
    }
    said[strcspn(said, "\n")] = '\0';
    fprintf(stderr, "ddrive-sim: --pil %s: %s at t=%u us (QEMU %s %d)%s%s\n", p->elf, how, p->now_us,
            WIFSIGNALED(st) ? "killed by signal" : "exit status",
            WIFSIGNALED(st) ? WTERMSIG(st) : WEXITSTATUS(st), said[0] ? ": " : "", said);
}

static bool flush_out(pil_t *p)
{
    size_t done = 0;
    while (done < p->out_len) {
        ssize_t n = write(p->to_fd, p->out + done, p->out_len - done);
        if (n < 0 && errno == EINTR)
            continue;
        if (n <= 0) {
            guest_died(p, "the guest stopped reading");
            return false;
        }
        done += (size_t)n;
    }
    p->out_len = 0;
    return true;
}

static bool put(pil_t *p, uint16_t type, const void *a, size_t alen, const void *b, size_t blen)
{
    pil_hdr_t h = { .type = type, .len = (uint16_t)(alen + blen) };
    if (p->out_len + sizeof h + alen + blen > sizeof p->out && !flush_out(p))
        return false;
    memcpy(p->out + p->out_len, &h, sizeof h);
    if (alen)
        memcpy(p->out + p->out_len + sizeof h, a, alen);
    if (blen)
        memcpy(p->out + p->out_len + sizeof h + alen, b, blen);
    p->out_len += sizeof h + alen + blen;
    return true;
}

static bool take(pil_t *p, void *dst, size_t len)
{
    uint8_t *d = dst;
    while (len > 0) {
        if (p->in_pos == p->in_len) {
            ssize_t n = read(p->from_fd, p->in, sizeof p->in);
            if (n < 0 && errno == EINTR)
                continue;
            if (n <= 0) {
                guest_died(p, p->hello.magic ? "the guest stopped"
                                             : "the guest stopped before its HELLO (not a PIL image, or it could "
                                               "not open /proc/self/fd/3 and 4 by semihosting)");
                return false;
            }
            p->in_len = (size_t)n;
            p->in_pos = 0;
        }
        size_t k = p->in_len - p->in_pos < len ? p->in_len - p->in_pos : len;
        memcpy(d, p->in + p->in_pos, k);
        p->in_pos += k;
        d += k;
        len -= k;
    }
    return true;
}

/* The next message from the guest into h and p->msg. */
static bool get(pil_t *p, pil_hdr_t *h)
{
    if (!flush_out(p) || !take(p, h, sizeof *h))
        return false;
    if (h->len > PIL_PAYLOAD_MAX) {
        guest_died(p, "a message too long for the channel");
        return false;
    }
    return take(p, p->msg, h->len);
}

static const char *fault_name(uint32_t kind)
{
    switch (kind) {
    case PIL_FAULT_HARDFAULT: return "HardFault";
    case PIL_FAULT_MEMMANAGE: return "MemManage fault";
    case PIL_FAULT_BUSFAULT: return "BusFault";
    case PIL_FAULT_USAGEFAULT: return "UsageFault";
    case PIL_FAULT_STACK: return "stack overflow (guard overwritten)";
    case PIL_FAULT_OVERRUN: return "step never returned (2^24 SysTick ticks)";
    case PIL_FAULT_PROTOCOL: return "channel protocol error";
    default: return "unknown fault";
    }
}

static void report_fault(pil_t *p, const pil_fault_t *f)
{
    p->failed = true;
    if (f->kind == PIL_FAULT_STACK) { /* found when the step returned: no PC of its own */
        fprintf(stderr,
                "ddrive-sim: --pil %s: guest stack overflow at t=%u us: the step overwrote the guard words "
                "below the stack (found when it returned, so no faulting PC or LR), stack %u of %u bytes used\n",
                p->elf, p->now_us, f->stack_used, p->hello.stack_size);
        return;
    }
    if (f->cfsr & (PIL_CFSR_MSTKERR | PIL_CFSR_STKERR)) { /* M4: the frame could not be stacked */
        fprintf(stderr,
                "ddrive-sim: --pil %s: guest stack overflow at t=%u us: %s while stacking (the stack ran into "
                "its MPU guard at MMFAR 0x%08x, so no frame: no PC or LR) SP 0x%08x CFSR 0x%08x HFSR 0x%08x, "
                "stack %u of %u bytes used\n",
                p->elf, p->now_us, fault_name(f->kind), f->mmfar, f->sp, f->cfsr, f->hfsr, f->stack_used,
                p->hello.stack_size);
        return;
    }
    fprintf(stderr,
            "ddrive-sim: --pil %s: guest %s at t=%u us: PC 0x%08x LR 0x%08x xPSR 0x%08x SP 0x%08x "
            "CFSR 0x%08x HFSR 0x%08x MMFAR 0x%08x BFAR 0x%08x, stack %u of %u bytes used\n",
            p->elf, fault_name(f->kind), p->now_us, f->pc, f->lr, f->xpsr, f->sp, f->cfsr, f->hfsr,
            f->mmfar, f->bfar, f->stack_used, p->hello.stack_size);
}

static bool reply(pil_t *p, bool ok, const void *data, size_t len)
{
    pil_reply_t r = { .ok = ok, .can_state = (uint32_t)hal_can_error_state(p->hal) };
    return put(p, PIL_MSG_REPLY, &r, sizeof r, data, len);
}

static void protocol(pil_t *p, const pil_hdr_t *h)
{
    char why[96];
    snprintf(why, sizeof why, "unexpected message %u (%u bytes) from the guest", h->type, h->len);
    p->failed = true;
    fprintf(stderr, "ddrive-sim: --pil %s: %s at t=%u us\n", p->elf, why, p->now_us);
}

/* Serve the guest's HAL calls until its DONE. */
static bool serve(pil_t *p)
{
    for (;;) {
        pil_hdr_t h;
        if (!get(p, &h))
            return false;
        switch (h.type) {
        case PIL_MSG_DONE: {
            pil_done_t d;
            if (h.len != sizeof d)
                break;
            memcpy(&d, p->msg, sizeof d);
            hal_pwm_set(p->hal, HAL_SIDE_LEFT, d.duty_q15[HAL_SIDE_LEFT]);
            hal_pwm_set(p->hal, HAL_SIDE_RIGHT, d.duty_q15[HAL_SIDE_RIGHT]);
            p->status = d.status;
            uint32_t ticks = d.ticks > p->hello.cal_base_ticks ? d.ticks - p->hello.cal_base_ticks : 0u;
            uint32_t insns = (uint32_t)(ticks * p->insn_per_tick + 0.5);
            if (p->steps == p->steps_cap) {
                size_t cap = p->steps_cap ? 2 * p->steps_cap : 4096;
                uint32_t *n = realloc(p->insns, cap * sizeof *n);
                if (n) {
                    p->insns = n;
                    p->steps_cap = cap;
                }
            }
            if (p->steps < p->steps_cap)
                p->insns[p->steps++] = insns;
            if (p->stats)
                fprintf(p->stats, "%u,%u\n", p->now_us, insns);
            return true;
        }
        case PIL_MSG_TX: {
            uint32_t n;
            if (h.len < sizeof n)
                break;
            memcpy(&n, p->msg, sizeof n);
            if (h.len != sizeof n + n * sizeof(hal_can_frame_t))
                break;
            for (uint32_t i = 0; i < n; i++) {
                hal_can_frame_t f;
                memcpy(&f, p->msg + sizeof n + i * sizeof f, sizeof f);
                /* PIL_TX_BATCH is only granted when hal_sim accepts every send */
                if (!hal_can_send(p->hal, &f)) {
                    p->failed = true;
                    fprintf(stderr, "ddrive-sim: --pil %s: a batched send was refused at t=%u us\n", p->elf,
                            p->now_us);
                    return false;
                }
            }
            continue;
        }
        case PIL_MSG_SEND: {
            hal_can_frame_t f;
            if (h.len != sizeof f)
                break;
            memcpy(&f, p->msg, sizeof f);
            if (!reply(p, hal_can_send(p->hal, &f), NULL, 0))
                return false;
            continue;
        }
        case PIL_MSG_NVM_READ: {
            pil_nvm_t q;
            uint8_t data[PIL_NVM_CHUNK];
            if (h.len != sizeof q)
                break;
            memcpy(&q, p->msg, sizeof q);
            bool ok = q.len <= sizeof data && hal_nvm_read(p->hal, q.addr, data, q.len);
            if (!reply(p, ok, data, ok ? q.len : 0))
                return false;
            continue;
        }
        case PIL_MSG_NVM_WRITE: {
            pil_nvm_t q;
            if (h.len < sizeof q)
                break;
            memcpy(&q, p->msg, sizeof q);
            if (h.len != sizeof q + q.len)
                break;
            if (!reply(p, hal_nvm_write(p->hal, q.addr, p->msg + sizeof q, q.len), NULL, 0))
                return false;
            continue;
        }
        case PIL_MSG_ESTOP_FILTER: {
            uint16_t ids[2];
            if (h.len != sizeof ids)
                break;
            memcpy(ids, p->msg, sizeof ids);
            hal_can_estop_filter(p->hal, ids[0], ids[1]);
            continue;
        }
        case PIL_MSG_FAULT: {
            pil_fault_t f;
            if (h.len != sizeof f)
                break;
            memcpy(&f, p->msg, sizeof f);
            report_fault(p, &f);
            return false;
        }
        default:
            break;
        }
        protocol(p, &h);
        return false;
    }
}

static bool send_events(pil_t *p)
{
    if (p->ev_count == 0)
        return true;
    uint32_t n = p->ev_count;
    p->ev_count = 0;
    return put(p, PIL_MSG_EVENTS, &n, sizeof n, p->ev, n * sizeof p->ev[0]);
}

static void add_event(pil_t *p, uint8_t kind, const hal_can_frame_t *f)
{
    if (p->failed)
        return;
    if (p->ev_count == PIL_EVENTS_MAX && !send_events(p))
        return;
    pil_event_t *e = &p->ev[p->ev_count++];
    memset(e, 0, sizeof *e);
    e->kind = kind;
    if (f)
        e->frame = *f;
}

/* STEP or INIT with this step's readings, then serve it to its DONE. */
static bool run(pil_t *p, uint16_t type, uint32_t now_us, uint8_t node_override)
{
    if (p->failed)
        return false;
    hal_t *h = p->hal;
    pil_step_t s = {
        .now_us = now_us,
        .current_ma = { hal_current_read_ma(h, HAL_SIDE_LEFT), hal_current_read_ma(h, HAL_SIDE_RIGHT) },
        .battery_mv = hal_battery_read_mv(h),
        .nvm_size = hal_nvm_size(h),
        .encoder = { hal_encoder_read(h, HAL_SIDE_LEFT), hal_encoder_read(h, HAL_SIDE_RIGHT) },
        .can_state = (uint8_t)hal_can_error_state(h),
        /* a send can only fail, or change the error state, on a bus, from a
         * non-zero TEC, bus-off, or with can-tx-fail: then each one asks */
        .tx_mode = (h->link == NULL && h->can_tec == 0 && !h->can_bus_off && h->can_tx_fail_percent <= 0.0)
                       ? (uint8_t)PIL_TX_BATCH : (uint8_t)PIL_TX_ASK,
        .node_override = node_override,
    };
    if (p->trigger && type == PIL_MSG_STEP && now_us >= p->trigger_us) {
        s.trigger = (uint8_t)p->trigger;
        p->trigger = 0;
    }
    p->now_us = now_us;
    return send_events(p) && put(p, type, &s, sizeof s, NULL, 0) && serve(p);
}

/* ---------------------------------------------------------------- start, stop */

static const char *const trigger_names[] = { [PIL_TRIGGER_HARDFAULT] = "hardfault", [PIL_TRIGGER_LOCKUP] = "lockup",
                                             [PIL_TRIGGER_STACK] = "stack-overflow", [PIL_TRIGGER_HANG] = "hang" };

static bool trigger_parse(const char *s, unsigned *kind, uint32_t *t_us)
{
    const char *at = strchr(s, '@');
    if (!at)
        return false;
    for (unsigned k = 1; k < sizeof trigger_names / sizeof trigger_names[0]; k++) {
        if (strlen(trigger_names[k]) == (size_t)(at - s) && strncmp(s, trigger_names[k], (size_t)(at - s)) == 0) {
            char *end;
            errno = 0;
            unsigned long us = strtoul(at + 1, &end, 10);
            if (errno || *end || end == at + 1 || us > UINT32_MAX)
                return false;
            *kind = k;
            *t_us = (uint32_t)us;
            return true;
        }
    }
    return false;
}

static bool parse_trigger(pil_t *p, const char *s)
{
    unsigned kind = 0;
    uint32_t t_us = 0;
    if (!trigger_parse(s, &kind, &t_us))
        return false;
    p->trigger = kind;
    p->trigger_us = t_us;
    return true;
}

bool pil_trigger_valid(const char *s)
{
    unsigned kind;
    uint32_t t_us;
    return trigger_parse(s, &kind, &t_us);
}

/* fd moved above the standard and channel numbers, close-on-exec. */
static int high_fd(int fd)
{
    int h = fcntl(fd, F_DUPFD_CLOEXEC, 10);
    close(fd);
    return h;
}

/* 0, or the exit code (2 bad input, 1 failure): the reason in err, or already on stderr */
static int pil_start(pil_t *p, const sim_opts_t *o, hal_t *hal, char *err, size_t err_len)
{
    p->pid = -1;
    p->to_fd = p->from_fd = p->err_fd = -1;
    p->hal = hal;
    p->elf = o->pil_path;
    if (o->pil_trigger && !parse_trigger(p, o->pil_trigger)) {
        snprintf(err, err_len, "--pil-trigger: want hardfault|lockup|stack-overflow|hang@MICROSECONDS, got '%s'",
                 o->pil_trigger);
        return 2;
    }
    p->machine = o->pil_machine ? o->pil_machine : pil_machine_for(o->pil_path, err, err_len);
    if (!p->machine)
        return 2;
    if (o->pil_stats_path) {
        p->stats = fopen(o->pil_stats_path, "w");
        if (!p->stats) {
            snprintf(err, err_len, "--pil-stats %s: %s", o->pil_stats_path, strerror(errno));
            return 2;
        }
        fputs("t_us,instructions\n", p->stats);
    }
    int down[2], up[2], errp[2];
    if (pipe(down) != 0 || pipe(up) != 0 || pipe(errp) != 0) {
        snprintf(err, err_len, "--pil: pipe: %s", strerror(errno));
        return 1;
    }
    down[0] = high_fd(down[0]);
    down[1] = high_fd(down[1]);
    up[0] = high_fd(up[0]);
    up[1] = high_fd(up[1]);
    errp[0] = high_fd(errp[0]);
    errp[1] = high_fd(errp[1]);
    const char *qemu = getenv("DDRIVE_QEMU") ? getenv("DDRIVE_QEMU") : PIL_QEMU_DEFAULT;
    char icount[64];
    snprintf(icount, sizeof icount, "shift=%d,align=off,sleep=off", PIL_ICOUNT_SHIFT);
    char *argv[] = { (char *)qemu, "-M", (char *)p->machine, "-kernel", (char *)o->pil_path, "-nodefaults", "-nic", "none",
                     "-display", "none", "-monitor", "none", "-serial", "none", "-no-reboot",
                     "-icount", icount, "-semihosting-config", "enable=on,target=native", NULL };
    posix_spawn_file_actions_t fa;
    posix_spawn_file_actions_init(&fa);
    posix_spawn_file_actions_adddup2(&fa, down[0], PIL_FD_IN);
    posix_spawn_file_actions_adddup2(&fa, up[1], PIL_FD_OUT);
    posix_spawn_file_actions_adddup2(&fa, errp[1], STDERR_FILENO);
    posix_spawn_file_actions_addopen(&fa, STDIN_FILENO, "/dev/null", O_RDONLY, 0);
    posix_spawn_file_actions_addopen(&fa, STDOUT_FILENO, "/dev/null", O_WRONLY, 0);
    /* its own process group: a terminal's Ctrl-C reaches ddrive-sim alone, which then
     * ends the run and QEMU in order (QUIT); if ddrive-sim dies, the guest reads the end
     * of its input and QEMU exits */
    posix_spawnattr_t attr;
    posix_spawnattr_init(&attr);
    posix_spawnattr_setpgroup(&attr, 0);
    posix_spawnattr_setflags(&attr, POSIX_SPAWN_SETPGROUP);
    int rc = posix_spawnp(&p->pid, qemu, &fa, &attr, argv, environ);
    posix_spawnattr_destroy(&attr);
    posix_spawn_file_actions_destroy(&fa);
    close(down[0]);
    close(up[1]);
    close(errp[1]);
    p->to_fd = down[1];
    p->from_fd = up[0];
    p->err_fd = errp[0];
    if (rc != 0) {
        p->pid = -1;
        snprintf(err, err_len, "--pil: cannot start %s: %s (install qemu-system-arm: tools/bootstrap)", qemu,
                 strerror(rc));
        return 1;
    }
    signal(SIGPIPE, SIG_IGN); /* a dead guest is an error line, not a silent exit */
    p->now_us = 0;
    pil_hdr_t h;
    if (!get(p, &h)) /* reported; before HELLO, most likely the guest could not open its pipes */
        return 1;
    if (h.type != PIL_MSG_HELLO || h.len != sizeof p->hello) {
        protocol(p, &h);
        return 1;
    }
    memcpy(&p->hello, p->msg, sizeof p->hello);
    if (p->hello.magic != PIL_MAGIC || p->hello.cal_loop_ticks <= p->hello.cal_base_ticks) {
        p->failed = true;
        fprintf(stderr, "ddrive-sim: --pil %s: not a PIL image of this channel version\n", p->elf);
        return 1;
    }
    p->insn_per_tick = (double)PIL_CAL_LOOP_INSNS / (p->hello.cal_loop_ticks - p->hello.cal_base_ticks);
    if (p->stats) {
        /* the exchange alone, before the firmware starts (a PING changes nothing in it) */
        struct timespec t0, t1;
        clock_gettime(CLOCK_MONOTONIC, &t0);
        for (unsigned i = 0; i < PIL_PINGS; i++) {
            if (!put(p, PIL_MSG_PING, NULL, 0, NULL, 0) || !get(p, &h))
                return 1;
            if (h.type != PIL_MSG_PONG) {
                protocol(p, &h);
                return 1;
            }
        }
        clock_gettime(CLOCK_MONOTONIC, &t1);
        p->ping_us = ((double)(t1.tv_sec - t0.tv_sec) * 1e6 + (double)(t1.tv_nsec - t0.tv_nsec) * 1e-3) / PIL_PINGS;
    }
    return 0;
}

static int cmp_u32(const void *a, const void *b)
{
    uint32_t x = *(const uint32_t *)a, y = *(const uint32_t *)b;
    return (x > y) - (x < y);
}

static void pil_stop(pil_t *p)
{
    if (p->pid > 0 && !p->failed && put(p, PIL_MSG_QUIT, NULL, 0, NULL, 0)) {
        pil_hdr_t h;
        if (get(p, &h) && h.type == PIL_MSG_BYE && h.len == sizeof(pil_bye_t)) {
            pil_bye_t b;
            memcpy(&b, p->msg, sizeof b);
            size_t n = p->steps;
            uint64_t sum = 0;
            for (size_t i = 0; i < n; i++)
                sum += p->insns[i];
            if (n)
                qsort(p->insns, n, sizeof *p->insns, cmp_u32);
            fprintf(stderr,
                    "ddrive-sim: --pil %s (%s, CPUID 0x%08x): stack high-water mark %u of %u bytes; "
                    "instructions per step over %zu steps: mean %.0f, p99 %u, worst %u",
                    p->elf, p->machine, p->hello.cpuid, b.stack_used, b.stack_size, n,
                    n ? (double)sum / (double)n : 0.0, n ? p->insns[(n * 99 + 99) / 100 - 1] : 0u,
                    n ? p->insns[n - 1] : 0u);
            if (p->ping_us > 0.0)
                fprintf(stderr, "; exchange round trip %.1f us (mean of %u)", p->ping_us, PIL_PINGS);
            fputc('\n', stderr);
        }
    }
    /* both pipes first: the guest exits on QUIT or on the end of its input, and a
     * guest blocked writing to us gets EPIPE rather than waiting for ever */
    if (p->to_fd >= 0)
        close(p->to_fd);
    if (p->from_fd >= 0)
        close(p->from_fd);
    if (p->pid > 0) {
        int st;
        while (waitpid(p->pid, &st, 0) < 0 && errno == EINTR) {
        }
    }
    if (p->err_fd >= 0)
        close(p->err_fd);
    if (p->stats)
        fclose(p->stats);
    free(p->insns);
}

/* ---------------------------------------------------------------- fwrun */

int fwrun_init(fwrun_t *r, hal_t *hal, const sim_opts_t *o, uint32_t now_us, uint8_t node_override)
{
    r->pil = NULL;
    if (!o->pil_path) {
        fw_init(&r->fw, hal, now_us, node_override);
        return 0;
    }
    r->pil = calloc(1, sizeof *r->pil);
    if (!r->pil) {
        fprintf(stderr, "ddrive-sim: --pil: out of memory\n");
        return 1;
    }
    char err[512];
    int rc = pil_start(r->pil, o, hal, err, sizeof err);
    if (rc != 0) {
        if (!r->pil->failed)
            fprintf(stderr, "ddrive-sim: %s\n", err);
        return rc;
    }
    return run(r->pil, PIL_MSG_INIT, now_us, node_override) ? 0 : 1;
}

void fwrun_rx(fwrun_t *r, const hal_can_frame_t *f)
{
    if (r->pil)
        add_event(r->pil, PIL_EVENT_RX, f);
    else
        fw_can_rx_isr(&r->fw, f);
}

void fwrun_estop(fwrun_t *r)
{
    if (r->pil)
        add_event(r->pil, PIL_EVENT_ESTOP, NULL);
    else
        fw_can_estop_isr(&r->fw);
}

bool fwrun_step(fwrun_t *r, uint32_t now_us)
{
    if (!r->pil) {
        fw_step(&r->fw, now_us);
        fw_background(&r->fw); /* between steps: a pending SAVE (docs/firmware.md section 8) */
        return true;
    }
    return run(r->pil, PIL_MSG_STEP, now_us, 0);
}

void fwrun_status(const fwrun_t *r, fw_status_t *st)
{
    if (r->pil)
        *st = r->pil->status;
    else
        fw_get_status(&r->fw, st);
}

void fwrun_close(fwrun_t *r)
{
    if (!r->pil)
        return;
    pil_stop(r->pil);
    free(r->pil);
    r->pil = NULL;
}
