/*
 * opts.c - ddrive-sim's command line.
 */
#include "opts.h"
#include "pil.h"

#include "faults.h"

#include <arpa/inet.h>
#include <ctype.h>
#include <errno.h>
#include <getopt.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

enum {
    OPT_CHANNEL = 'c',
    OPT_HELP = 'h',
    OPT_NODE = 'n',
    OPT_ROBOT = 256,
    OPT_NVM,
    OPT_SPEED,
    OPT_DURATION,
    OPT_TRUTH,
    OPT_LOG,
    OPT_REPLAY,
    OPT_FAULT,
    OPT_OPEN_LOOP,
    OPT_OUT,
    OPT_SAMPLE_PERIOD,
    OPT_EPOCH_US,
    OPT_TX_LOG,
    OPT_SEED,
    OPT_ESTOP_LOG,
    OPT_LOCKSTEP,
    OPT_PRINT_FACTORY,
    OPT_SOCKETCAND,
    OPT_SOCKETCAND_JOIN,
    OPT_SOCKETCAND_REMOTE,
    OPT_PIL,
    OPT_PIL_MACHINE,
    OPT_PIL_STATS,
    OPT_PIL_TRIGGER,
};

static const struct option long_opts[] = {
    { "channel", required_argument, NULL, OPT_CHANNEL },
    { "node", required_argument, NULL, OPT_NODE },
    { "robot", required_argument, NULL, OPT_ROBOT },
    { "nvm", required_argument, NULL, OPT_NVM },
    { "speed", required_argument, NULL, OPT_SPEED },
    { "duration", required_argument, NULL, OPT_DURATION },
    { "truth", no_argument, NULL, OPT_TRUTH },
    { "log", required_argument, NULL, OPT_LOG },
    { "replay", required_argument, NULL, OPT_REPLAY },
    { "fault", required_argument, NULL, OPT_FAULT },
    { "open-loop", required_argument, NULL, OPT_OPEN_LOOP },
    { "out", required_argument, NULL, OPT_OUT },
    { "sample-period", required_argument, NULL, OPT_SAMPLE_PERIOD },
    { "epoch-us", required_argument, NULL, OPT_EPOCH_US },
    { "tx-log", required_argument, NULL, OPT_TX_LOG },
    { "seed", required_argument, NULL, OPT_SEED },
    { "estop-log", required_argument, NULL, OPT_ESTOP_LOG },
    { "lockstep", no_argument, NULL, OPT_LOCKSTEP },
    { "print-factory", no_argument, NULL, OPT_PRINT_FACTORY },
    { "socketcand", required_argument, NULL, OPT_SOCKETCAND },
    { "socketcand-join", required_argument, NULL, OPT_SOCKETCAND_JOIN },
    { "socketcand-remote", no_argument, NULL, OPT_SOCKETCAND_REMOTE },
    { "pil", required_argument, NULL, OPT_PIL },
    { "pil-machine", required_argument, NULL, OPT_PIL_MACHINE },
    { "pil-stats", required_argument, NULL, OPT_PIL_STATS },
    { "pil-trigger", required_argument, NULL, OPT_PIL_TRIGGER },
    { "help", no_argument, NULL, OPT_HELP },
    { NULL, 0, NULL, 0 },
};

void sim_opts_usage(FILE *f)
{
    fputs("usage:\n"
          "  ddrive-sim [--channel vcan0] [--node 1] [--robot robots/default.ini] [--nvm FILE]\n"
          "             [--speed 1.0] [--duration SECONDS] [--truth] [--log FILE.csv|FILE.mcap]\n"
          "             [--replay FILE.log|FILE.mcap] [--fault KIND@T[+DURATION][:ARG]]...\n"
          "             [--epoch-us N] [--tx-log FILE.log] [--estop-log FILE.log] [--seed N]\n"
          "             [--lockstep] [--socketcand [ADDR:]PORT [--socketcand-remote]]\n"
          "             [--socketcand-join HOST:PORT]\n"
          "             [--lockstep] [--pil ELF [--pil-stats FILE.csv]]\n"
          "  ddrive-sim --open-loop VOLTAGES.csv --out STATE.csv [--robot FILE] [--sample-period 0.001]\n"
          "  ddrive-sim --print-factory [--robot FILE]\n"
          "\n"
          "closed loop: the firmware and the plant, talking CAN on --channel\n"
          "  --channel IF       SocketCAN interface (default vcan0)\n"
          "  --node N           CAN node id 1..62 (default: the stored parameter, else 1)\n"
          "  --robot FILE       robot file, INI (default: the built-in default robot,\n"
          "                     the same as robots/default.ini)\n"
          "  --nvm FILE         parameter store file (default: in memory)\n"
          "  --speed X          1 = real time, N = N times faster, 0 = as fast as possible\n"
          "  --duration S       stop after S seconds of simulated time (default: until\n"
          "                     signalled; with --replay, 1 s after the log's last frame)\n"
          "  --truth            send the plant's true pose as SIM_TRUTH\n"
          "  --log FILE.csv     write a CSV row of plant and firmware state every odometry period;\n"
          "                     a FILE.mcap is an MCAP recording instead: every frame, decoded,\n"
          "                     and that state (docs/foxglove.md)\n"
          "  --replay FILE.log  feed a candump-format log (or the rx frames of a FILE.mcap)\n"
          "                     to the firmware at its timestamps,\n"
          "                     with no bus unless --channel is given; the run ends 1 s of\n"
          "                     simulated time after the last frame (--duration overrides)\n"
          "  --epoch-us N       the firmware's free-running 32-bit microsecond time base\n"
          "                     reads N at simulated time 0 (default 0), so that a short\n"
          "                     run crosses its 2^32 us wrap; the plant's time, --log and\n"
          "                     --tx-log still start at 0. Test support.\n"
          "  --tx-log FILE.log  write every frame the firmware and the simulator send in\n"
          "                     candump -L format, stamped with the simulated time of the\n"
          "                     step that sent it and the --channel name. With --replay\n"
          "                     and no --channel there is no bus, and this file is where\n"
          "                     the frames go (every other run needs the CAN interface).\n"
          "                     Test support: periods checked without a bus.\n"
          "  --estop-log FILE.log  write every ESTOP frame that reached the firmware (its\n"
          "                     own receive FIFO, docs/protocol.md), candump -L format,\n"
          "                     stamped with the simulated time of the step that obeyed\n"
          "                     it. Test support.\n"
          "  --seed N           seed of the robot file's noise imperfections, 0..2^64-1\n"
          "                     (overrides its [imperfections] seed)\n"
          "  --lockstep         simulated time advances only when the host grants it:\n"
          "                     SIM_STEP runs N control periods, then the simulator sends\n"
          "                     SIM_CLOCK (docs/lockstep.md); not with --speed or --replay\n"
          "  --socketcand [ADDR:]PORT  no SocketCAN: serve the bus over TCP as a socketcand\n"
          "                     server (rawmode; python-can's interface=\"socketcand\"),\n"
          "                     bus name --channel; ADDR default 127.0.0.1, PORT 0 = a free\n"
          "                     one; prints \"socketcand ADDR:PORT\" once it listens\n"
          "  --socketcand-remote  a non-loopback ADDR is meant (the protocol has no\n"
          "                     authentication: anyone who reaches the port drives the robot)\n"
          "  --socketcand-join HOST:PORT  be a client of another ddrive-sim --socketcand:\n"
          "                     several robots on one bus (docs/simulator.md §8)\n"
          "  --pil ELF          run the firmware image ELF (make firmware-pil) in QEMU,\n"
          "                     processor in the loop, instead of the built-in firmware\n"
          "                     (docs/pil.md); --pil-machine NAME overrides the QEMU machine\n"
          "                     its build attributes choose, --pil-stats FILE.csv writes the\n"
          "                     instructions of each step, --pil-trigger KIND@US (hardfault,\n"
          "                     lockup, stack-overflow, hang) faults the guest: test support\n",
          f);
    fputs(faults_help, f);
    fputs("open loop: the plant alone, from rest at the origin\n"
          "  --open-loop FILE   input CSV t,left_voltage,right_voltage (piecewise constant)\n"
          "  --out FILE         output CSV t,x,y,theta,v,omega,left_speed,right_speed,\n"
          "                     left_current,right_current (SI units)\n"
          "  --sample-period S  output period in s (default 0.001)\n"
          "  --help             this text\n"
          "robot: --print-factory prints the robot file's factory configuration of the\n"
          "  firmware (the parameters it seeds, docs/robots.md) and its physical figures,\n"
          "  as JSON, and exits; ddrive configure uses it\n"
          "exit status: 0 ok; 1 no CAN interface, or an I/O error while running;\n"
          "  2 bad arguments, or a file named by one that cannot be opened or is\n"
          "  malformed (the message names the option or file, the line and the key)\n",
          f);
}

static bool fail(char *err, size_t err_len, const char *opt, const char *why, const char *arg)
{
    if (err_len > 0) {
        if (arg != NULL)
            snprintf(err, err_len, "--%s: %s, got '%s'", opt, why, arg);
        else
            snprintf(err, err_len, "--%s: %s", opt, why);
    }
    return false;
}

/* [ADDR:]PORT into addr (default def) and *port; false if malformed. */
static bool parse_hostport(const char *s, const char *def, bool need_addr, char *addr, size_t addr_len,
                           uint16_t *port)
{
    const char *colon = strrchr(s, ':');
    const char *p = colon ? colon + 1 : s;
    size_t alen = colon ? (size_t)(colon - s) : 0;
    if ((colon == NULL && need_addr) || (colon != NULL && (alen == 0 || alen >= addr_len)))
        return false;
    char *end = NULL;
    errno = 0;
    unsigned long n = strtoul(p, &end, 10);
    if (!isdigit((unsigned char)p[0]) || *end != '\0' || errno != 0 || n > 65535u)
        return false;
    if (colon) {
        memcpy(addr, s, alen);
        addr[alen] = '\0';
    } else {
        snprintf(addr, addr_len, "%s", def);
    }
    *port = (uint16_t)n;
    return true;
}

static bool parse_double(const char *s, double *out)
{
    char *end = NULL;
    errno = 0;
    double v = strtod(s, &end);
    if (end == s || *end != '\0' || errno == ERANGE || !isfinite(v))
        return false;
    *out = v;
    return true;
}

/* KIND@T[+DURATION][:ARG]: a non-empty kind, then a number T >= 0, then
 * optionally '+' and a number DURATION > 0; faults_add() checks the rest.
 * Returns NULL when the shape is right, else what is wrong. */
static const char *fault_shape_error(const char *s)
{
    static const char shape[] = "expected KIND@T[+DURATION][:ARG] with T >= 0 seconds";
    const char *at = strchr(s, '@');
    if (at == NULL || at == s)
        return shape;
    const char *colon = strchr(at + 1, ':');
    size_t len = colon ? (size_t)(colon - at - 1) : strlen(at + 1);
    char t[64];
    if (len == 0 || len >= sizeof t)
        return shape;
    memcpy(t, at + 1, len);
    t[len] = '\0';
    /* the '+' of DURATION: the first one that is not an exponent's sign (so
     * "1e+2+3" is T = 100, DURATION = 3) */
    char *plus = NULL;
    for (char *q = t + 1; *q != '\0'; q++)
        if (*q == '+' && q[-1] != 'e' && q[-1] != 'E') {
            plus = q;
            break;
        }
    double v, d;
    if (plus != NULL) {
        *plus = '\0';
        if (!parse_double(plus + 1, &d) || !(d > 0.0))
            return "expected KIND@T+DURATION[:ARG] with DURATION > 0 seconds";
    }
    if (!parse_double(t, &v) || !(v >= 0.0) || (colon != NULL && colon[1] == '\0'))
        return shape;
    return NULL;
}

bool sim_opts_parse(sim_opts_t *o, int argc, char **argv, char *err, size_t err_len)
{
    memset(o, 0, sizeof *o);
    o->channel = "vcan0";
    o->node = 1;
    o->speed = 1.0;
    o->sample_period_s = 0.001;
    if (err_len > 0)
        err[0] = '\0';
    const char *closed_only = NULL; /* first closed-loop-only option seen */
    bool period_given = false;
    bool speed_given = false;

    optind = 0; /* full re-initialisation (glibc), so the parser can run again */
    opterr = 0;
    int c;
    while ((c = getopt_long(argc, argv, ":h", long_opts, NULL)) != -1) {
        const char *arg = optarg;
        double v;
        switch (c) {
        case OPT_CHANNEL:
            if (arg[0] == '\0')
                return fail(err, err_len, "channel", "must not be empty", NULL);
            o->channel = arg;
            o->channel_given = true;
            closed_only = closed_only ? closed_only : "channel";
            break;
        case OPT_NODE: {
            char *end = NULL;
            errno = 0;
            long n = strtol(arg, &end, 10);
            if (end == arg || *end != '\0' || errno != 0 || n < 1 || n > 62)
                return fail(err, err_len, "node", "must be an integer in 1..62", arg);
            o->node = (int)n;
            o->node_given = true;
            closed_only = closed_only ? closed_only : "node";
            break;
        }
        case OPT_ROBOT:
            o->robot_path = arg;
            break;
        case OPT_NVM:
            o->nvm_path = arg;
            closed_only = closed_only ? closed_only : "nvm";
            break;
        case OPT_SPEED:
            if (!parse_double(arg, &v) || v < 0.0)
                return fail(err, err_len, "speed", "must be a number >= 0", arg);
            o->speed = v;
            speed_given = true;
            closed_only = closed_only ? closed_only : "speed";
            break;
        case OPT_DURATION:
            if (!parse_double(arg, &v) || !(v > 0.0))
                return fail(err, err_len, "duration", "must be a number of seconds > 0", arg);
            o->duration_s = v;
            closed_only = closed_only ? closed_only : "duration";
            break;
        case OPT_TRUTH:
            o->truth = true;
            closed_only = closed_only ? closed_only : "truth";
            break;
        case OPT_LOG:
            o->log_path = arg;
            closed_only = closed_only ? closed_only : "log";
            break;
        case OPT_REPLAY:
            o->replay_path = arg;
            closed_only = closed_only ? closed_only : "replay";
            break;
        case OPT_FAULT: {
            const char *why = fault_shape_error(arg);
            if (why != NULL)
                return fail(err, err_len, "fault", why, arg);
            if (o->fault_count >= SIM_OPTS_MAX_FAULTS)
                return fail(err, err_len, "fault", "at most 16 faults", arg);
            o->faults[o->fault_count++] = arg;
            closed_only = closed_only ? closed_only : "fault";
            break;
        }
        case OPT_EPOCH_US: {
            char *end = NULL;
            errno = 0;
            int base = arg[0] == '0' && (arg[1] == 'x' || arg[1] == 'X') ? 16 : 10; /* no octal */
            unsigned long long n = strtoull(arg, &end, base);
            if (!isdigit((unsigned char)arg[0]) || end == arg || *end != '\0' || errno != 0 ||
                n > UINT32_MAX)
                return fail(err, err_len, "epoch-us", "must be an integer in 0..4294967295", arg);
            o->epoch_us = (uint32_t)n;
            closed_only = closed_only ? closed_only : "epoch-us";
            break;
        }
        case OPT_SEED: {
            char *end = NULL;
            errno = 0;
            unsigned long long n = strtoull(arg, &end, 10);
            if (!isdigit((unsigned char)arg[0]) || end == arg || *end != '\0' || errno != 0)
                return fail(err, err_len, "seed", "must be an integer in 0..18446744073709551615", arg);
            o->seed = (uint64_t)n;
            o->seed_given = true;
            break;
        }
        case OPT_TX_LOG:
            o->tx_log_path = arg;
            closed_only = closed_only ? closed_only : "tx-log";
            break;
        case OPT_ESTOP_LOG:
            o->estop_log_path = arg;
            closed_only = closed_only ? closed_only : "estop-log";
            break;
        case OPT_PRINT_FACTORY:
            o->print_factory = true;
            break;
        case OPT_PIL:
            o->pil_path = arg;
            closed_only = closed_only ? closed_only : "pil";
            break;
        case OPT_PIL_MACHINE:
            o->pil_machine = arg;
            closed_only = closed_only ? closed_only : "pil-machine";
            break;
        case OPT_PIL_STATS:
            o->pil_stats_path = arg;
            closed_only = closed_only ? closed_only : "pil-stats";
            break;
        case OPT_PIL_TRIGGER:
            o->pil_trigger = arg;
            closed_only = closed_only ? closed_only : "pil-trigger";
            break;
        case OPT_LOCKSTEP:
            o->lockstep = true;
            closed_only = closed_only ? closed_only : "lockstep";
            break;
        case OPT_SOCKETCAND:
        case OPT_SOCKETCAND_JOIN: {
            const bool join = c == OPT_SOCKETCAND_JOIN;
            const char *name = join ? "socketcand-join" : "socketcand";
            if (o->socketcand)
                return fail(err, err_len, name, "--socketcand and --socketcand-join: one, once", arg);
            if (!parse_hostport(arg, "127.0.0.1", join, o->socketcand_addr, sizeof o->socketcand_addr,
                                &o->socketcand_port) || (join && o->socketcand_port == 0))
                return fail(err, err_len, name, join ? "expected HOST:PORT" : "expected [ADDR:]PORT", arg);
            o->socketcand = true;
            o->socketcand_join = join;
            closed_only = closed_only ? closed_only : name;
            break;
        }
        case OPT_SOCKETCAND_REMOTE:
            o->socketcand_remote = true;
            closed_only = closed_only ? closed_only : "socketcand-remote";
            break;
        case OPT_OPEN_LOOP:
            o->open_loop_in = arg;
            break;
        case OPT_OUT:
            o->open_loop_out = arg;
            break;
        case OPT_SAMPLE_PERIOD:
            if (!parse_double(arg, &v) || !(v > 0.0))
                return fail(err, err_len, "sample-period", "must be a number of seconds > 0", arg);
            o->sample_period_s = v;
            period_given = true;
            break;
        case OPT_HELP:
            o->help = true;
            break;
        case ':': {
            const char *name = argv[optind - 1];
            if (err_len > 0)
                snprintf(err, err_len, "%s: needs an argument", name);
            return false;
        }
        default: {
            const char *name = argv[optind - 1];
            if (err_len > 0)
                snprintf(err, err_len, "%s: unknown option", name);
            return false;
        }
        }
    }
    if (optind < argc) {
        if (err_len > 0)
            snprintf(err, err_len, "%s: unexpected argument", argv[optind]);
        return false;
    }
    if (o->help)
        return true;
    if (o->open_loop_in != NULL) {
        if (o->open_loop_out == NULL)
            return fail(err, err_len, "open-loop", "needs --out STATE.csv", NULL);
        if (closed_only != NULL) {
            if (err_len > 0)
                snprintf(err, err_len, "--%s: not used with --open-loop", closed_only);
            return false;
        }
    } else {
        if (o->lockstep && speed_given)
            return fail(err, err_len, "speed", "not used with --lockstep (the host sets the pace)", NULL);
        if (o->lockstep && o->replay_path != NULL)
            return fail(err, err_len, "replay", "not used with --lockstep", NULL);
        if (o->open_loop_out != NULL)
            return fail(err, err_len, "out", "only with --open-loop", NULL);
        if (o->socketcand_remote && (!o->socketcand || o->socketcand_join))
            return fail(err, err_len, "socketcand-remote", "only with --socketcand", NULL);
        struct in_addr a;
        if (o->socketcand && inet_pton(AF_INET, o->socketcand_addr, &a) != 1)
            return fail(err, err_len, o->socketcand_join ? "socketcand-join" : "socketcand",
                        "not an IPv4 address", o->socketcand_addr);
        if (o->socketcand && !o->socketcand_join && (ntohl(a.s_addr) >> 24) != 127u &&
            !o->socketcand_remote)
            return fail(err, err_len, "socketcand",
                        "not a loopback address: anyone who reaches it drives the robot "
                        "(add --socketcand-remote to mean it)", o->socketcand_addr);
        if (!o->pil_path && (o->pil_machine || o->pil_stats_path || o->pil_trigger))
            return fail(err, err_len, o->pil_machine ? "pil-machine" : o->pil_stats_path ? "pil-stats" : "pil-trigger",
                        "only with --pil", NULL);
        if (o->pil_trigger && !pil_trigger_valid(o->pil_trigger))
            return fail(err, err_len, "pil-trigger", "want hardfault|lockup|stack-overflow|hang@MICROSECONDS",
                        o->pil_trigger);
        if (period_given)
            return fail(err, err_len, "sample-period", "only with --open-loop", NULL);
    }
    return true;
}
